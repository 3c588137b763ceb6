"""An ordinary vendor pantograph FMU (FMI 2.0 co-simulation, hand-written C, no FMU state, one
input z_wire [mm]): `vendor_min_pantograph.c` + `vendor_min_pantograph.xml`, compiled with the
system C compiler against fmpy's FMI 2.0 headers and zipped here.

    fmu = build_min_vendor_fmu(tmp_path)          # Path to VendorMinPantograph.fmu, or None
    if fmu is None:
        pytest.skip(NO_COMPILER)

`build_min_vendor_fmu(dest_folder, fmu_name=...) -> Path | None`: None when there is no C
compiler (cc, gcc or clang) on PATH; a RuntimeError with the compiler's output when it fails.
The FMU's variables, units and equations are in the header comment of the C file.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "vendor_min_pantograph.c"
DESCRIPTION = HERE / "vendor_min_pantograph.xml"
MODEL_IDENTIFIER = "vendor_min_pantograph"
FMU_NAME = "VendorMinPantograph.fmu"
NO_COMPILER = ("no C compiler (cc, gcc or clang) on PATH: the minimal vendor FMU "
               "(tests/vendor_min_pantograph.c) is C source")

# Its variables (name -> (causality, unit, value reference)), as vendor_min_pantograph.xml says.
VARIABLES = {
    "z_wire": ("input", "mm", 0), "F_contact": ("output", "N", 1), "z_head": ("output", "mm", 2),
    "F_static": ("parameter", "N", 10), "v_train": ("parameter", "km/h", 11),
    "c_aero2": ("parameter", "N/(km/h)^2", 12), "c_aero1": ("parameter", "N/(km/h)", 13),
    "c_aero0": ("parameter", "N", 14), "k_contact": ("parameter", "N/mm", 15),
    "m_head": ("parameter", "kg", 16), "m_frame": ("parameter", "kg", 17),
    "k_head": ("parameter", "N/m", 18), "k_frame": ("parameter", "N/m", 19),
    "d_head": ("parameter", "N.s/m", 20), "d_frame": ("parameter", "N.s/m", 21),
    "z_working": ("parameter", "mm", 22),
}


def compiler() -> str | None:
    """The first of cc, gcc, clang on PATH, or None."""
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def fmi2_headers() -> Path:
    """fmpy's folder of FMI headers (fmi2Functions.h, fmi2FunctionTypes.h, fmi2TypesPlatform.h)."""
    import fmpy

    folder = Path(fmpy.__file__).parent / "c-code"
    missing = [h for h in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
               if not (folder / h).is_file()]
    if missing:
        raise RuntimeError(f"fmpy {fmpy.__version__} has no FMI 2.0 header(s) {missing} in "
                           f"{folder}")
    return folder


def zip_fmu(folder: Path, dest: Path) -> Path:
    """Zip the FMU folder's files (paths relative to it) into dest."""
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zf:
        for f in sorted(folder.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(folder).as_posix())
    return dest


def build_min_vendor_fmu(dest_folder, fmu_name: str = FMU_NAME) -> Path | None:
    """Compile vendor_min_pantograph.c and zip it with its model description as
    dest_folder/fmu_name (binaries/<platform>/vendor_min_pantograph<ext>, modelDescription.xml).
    None when there is no C compiler; RuntimeError when the compilation fails."""
    import fmpy

    cc = compiler()
    if cc is None:
        return None
    dest_folder = Path(dest_folder)
    dest_folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=dest_folder, prefix=".build-") as tmp:
        build = Path(tmp)
        binaries = build / "binaries" / fmpy.platform  # FMI 2.0: linux64, win64, darwin64
        binaries.mkdir(parents=True)
        lib = binaries / f"{MODEL_IDENTIFIER}{fmpy.sharedLibraryExtension}"
        done = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-std=c99", "-Wall",
                               f"-I{fmi2_headers()}", str(SOURCE), "-o", str(lib), "-lm"],
                              capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{cc} could not compile {SOURCE.name}:\n{done.stderr}")
        shutil.copy(DESCRIPTION, build / "modelDescription.xml")
        return zip_fmu(build, dest_folder / fmu_name)
