"""The one error type for user input inside the orchestrator: every problem found at once.

`InputProblems(origin, problems)` names the input (a scenario file, a sweep file, a command-line
option, an FMU) and lists each problem with what was expected, FMPy's
`validate_model_description` style: a user fixes them all in one go instead of one per run.
Layers raise it (or a subclass naming the kind of input); only `cli/` prints it.
"""

from __future__ import annotations

from typing import Sequence


class InputProblems(ValueError):
    """User input that cannot be used; `origin` names it, `problems` lists what is wrong."""

    kind = "input"

    def __init__(self, origin: str, problems: Sequence[str] | str):
        self.origin = origin
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        super().__init__(self.format())

    def format(self) -> str:
        body = "\n".join(f"  - {p}" for p in self.problems)
        head = f"invalid {self.kind} {self.origin}" if self.origin else f"invalid {self.kind}"
        return f"{head}:\n{body}"


class InputProblem(InputProblems):
    """One problem, said in one message (a command-line option, a sweep file, an FMU that
    refuses the scenario): the message is the whole text."""

    def __init__(self, message: str):
        super().__init__("", [message])

    def format(self) -> str:
        return self.problems[0]
