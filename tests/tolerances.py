"""Test tolerances in one place, each with the reason it is what it is."""

# Finite-difference checks of analytic derivatives (central differences, step ~1e-7 relative):
# truncation ~h^2 and round-off ~eps/h give ~1e-8 relative; 1e-6 leaves margin.
FD_DERIVATIVE_REL = 1e-6

# Cubic Hermite beams reproduce Euler-Bernoulli's nodal deflection under nodal point loads
# exactly; what is left is the geometric nonlinearity of a 1e-5 L deflection and round-off.
BEAM_THEORY_REL = 1e-4

# Tensioned beam: cubic elements do not represent the exponential boundary layer exactly;
# with 64 elements on 2 m (h = 3 cm vs sqrt(EI/T) = 10 cm) the error is well below 0.5 %.
TENSIONED_BEAM_REL = 5e-3

# Elastic catenary (Irvine): the element is a discretisation of the same continuum; 1e-5
# relative is far above round-off and far below any physical effect.
ELASTIC_CATENARY_REL = 1e-5

# The parabola w L^2 / (8 H) neglects the catenary's cosh terms ((wL/2H)^2 / 12 ~ 5e-5 here) and
# the 0.14 % stretch of the weight per unit length; 0.5 % covers both with margin.
PARABOLIC_SAG_REL = 5e-3

# The acceptance: heights at the droppers within 0.1 mm, tensions within 0.1 %.
HEIGHT_ABS_M = 1e-4
TENSION_REL = 1e-3

# Re-solving statics from the found lengths must return the same geometry; Newton converges to
# round-off, so 1 um is generous and still meaningless physically.
RESOLVE_ABS_M = 1e-6

# 2D and 3D (with stagger) differ only by the stagger's 1e-4 relative change in wire length.
DIM_AGREEMENT_M = 1e-4

# The benchmark-type line's nominal dropper lengths come from another code (issue 2: within 1 cm).
BENCHMARK_DROPPER_ABS_M = 1e-2

# A vendor pantograph FMU with only the wire height as input (tests/vendor_min_pantograph.c:
# symplectic Euler sub-steps, the wire held over each step, no rollback: predicted-explicit
# coupling) against our pantograph preset with the same parameters (trapezoidal, wire ramped,
# predicted-implicit): within 1 % (issue 11). Measured, EN 50318 300 km/h spans 5-6: -0.6 %
# (x 30-570 m), mean +0.02 N; seed-base 330 km/h: +0.99 %; at 0.5 ms the seed case is +0.5 %:
# the rest is the vendor's own integrator.
VENDOR_MIN_STD_REL = 0.01
# The seed-base 330 km/h case runs at 0.5 ms: the C FMU takes no wire rate, so its wire is held
# over each macro step, a first-order coupling error (our pantograph gets the wire ramped).
# Measured std against our pantograph: +0.99 % at 1 ms, +0.46 % at 0.5 ms (halves with the
# step); extrapolated to h -> 0 both give 38.49-38.51 N (-0.07 %). Neither the algorithm (our
# FMU: predicted-explicit 38.4455 N, predicted-implicit 38.4463 N) nor the C's 0.1 ms sub-steps
# (0.01 ms: -0.1 %) account for it. At 1 ms the test could not hold with margin. The same hold
# moves the mean over the first (half) span: +1.5 N at 1 ms, +0.82 N at 0.5 ms, from the same
# static start (119.5573 N for both): a response difference, not a start-up transient.
VENDOR_MIN_SEED_STEP_S = 5e-4
VENDOR_MIN_MEAN_ABS_N = 1.0
# The static start: the mean force over the first span within 1 N of our pantograph's (no
# start-up transient after the settling), and the settled static force equal to ours.
VENDOR_MIN_FIRST_SPAN_ABS_N = 1.0
VENDOR_MIN_STATIC_ABS_N = 1e-3

# The modal catenary with every mode kept is the full model's generalised-alpha step in another
# basis: the two agree to round-off (heights of metres, displacements of centimetres; 1e-9 m is
# ~1e5 eps of the height and still nothing physical).
MODAL_ALL_MODES_ABS_M = 1e-9

# The fast path's acceptance (issue 12, PRODUCT.md): every EN 50367 statistic of the modal model
# within 1 % (standard deviation), 1 N (mean, statistical and actual maxima and minima) and 1 mm
# (support uplift) of the full model's.
FAST_STD_REL = 1e-2
FAST_FORCE_ABS_N = 1.0
FAST_UPLIFT_ABS_MM = 1.0
FAST_STATS_N = ("mean", "statistical_max", "statistical_min", "actual_max", "actual_min")


def assert_within_fast_acceptance(full, fast) -> None:
    """Every pantograph's EN 50367 statistics (evaluate()'s dicts) of a fast catenary within the
    acceptance above of the full model's."""
    for a, b in zip(full, fast, strict=True):
        assert abs(b["std"] - a["std"]) <= FAST_STD_REL * a["std"]
        for key in FAST_STATS_N:
            assert abs(b[key] - a[key]) <= FAST_FORCE_ABS_N, key
        assert (abs(b["max_uplift_at_support_mm"] - a["max_uplift_at_support_mm"])
                <= FAST_UPLIFT_ABS_MM)

# The moving window's interpolation of the coarse part: a cubic field along the contact wire is
# reproduced exactly by the cubic Hermite interpolation (values of order 1, round-off ~1e-15).
WINDOW_INTERPOLATION_ABS = 1e-12
# A window over the whole line: its coordinates are every free DOF in the same order, T the
# identity, so its step is the full model's (heights of metres, velocities of m/s: round-off).
WINDOW_WHOLE_LINE_ABS_M = 1e-12

# The modal core's fast step against the step it replaced (modal_reference.py): the same
# algorithm with its operations grouped and ordered differently, so the two differ by round-off
# only (measured ~1e-14 m on heights of metres, ~1e-11 N on dropper forces of ~100 N); what
# issue 12 asks of the rewrite: 1e-12 m on heights, 1e-9 N on forces.
MODAL_STEP_HEIGHT_ABS_M = 1e-12
MODAL_STEP_FORCE_ABS_N = 1e-9

# The static start with the residual flexibility: the kept modes plus the static correction of
# the loads reproduce K^-1 F at the load point; what is left is the residual block's round-off
# and the droppers' slack state (none at the static start here); 1 um is far below both models'
# discretisation.
MODAL_STATIC_ABS_M = 1e-6

# Eigenvalues of the catenary pencil (K, M) from three solvers (dense LAPACK, sliced shift-invert
# Lanczos, banded reduction with inverse iteration; catenary_fmu/eigen.py): each is backward stable relative to the pencil's norm, so the lowest eigenvalues
# carry relative errors of ~1e-9 (measured 1.6e-9); 1e-7 still tells any missed or doubled mode
# apart (neighbouring eigenvalues differ by per cents).
EIGENVALUE_REL = 1e-7
# Each mode's relative residual ||K phi - lambda M phi|| / ||K phi||: the banded solver's own
# acceptance (eigen.RESIDUAL_TOL, measured <= 1e-10 on the EN 50318 and seed lines; ARPACK's
# ~1e-13).
EIGENVECTOR_RESIDUAL = 1e-9

# The pantograph's step with the contact set held is one matrix product (the sub-steps composed,
# model.py `_affine_operator`) instead of ten sub-steps: the same arithmetic in another order,
# so one step agrees with the sub-step recursion to round-off (measured ~1e-15 relative to the
# state's scale); whole runs of every master algorithm agree with the sub-step model to 3e-13
# of the force's scale (implicit: 2e-11, its Newton stops at 1e-7 relative, so round-off moves
# where it stops). 1e-12 per step is far above round-off, far below anything physical.
PANTOGRAPH_STEP_REL = 1e-12

# A sweep on dask workers that share no files with the client (issue 15) against the local
# process pool: the same scenario data, line files and FMU bytes, so the same arithmetic; the
# worker may run other builds of numpy/scipy (its own environment), whose round-off in the
# solves stays far below this (measured: identical to the last bit with the same wheels).
CLUSTER_POOL_REL = 1e-9
CLUSTER_POOL_ABS = 1e-9  # statistics that are zero (contact loss %, uplift of no support)

# SSP archives run in libcosim (issue 14, tests/test_ssp.py). libcosim's fixed-step master holds
# the inputs over each step, as our jacobi algorithm does, from the same static start (the
# archive carries it as initial values): the contact-force standard deviations agree within 1 %
# (measured 1e-5 relative on EN 50318 at 300 km/h over span 2: the same arithmetic, another
# master). Against `ocl-cosim run` (the predicted-implicit master), the 3 %: met by the
# held archive on EN 50318 over span 2 (2.5 %, the Jacobi coupling's cost) and by the archive
# with the catenary's prediction wired (`--coupling predicted`: 0.3 %) in the shorter windows
# where held inputs cost 3 to 5 % (our own jacobi master as much; docs/fmus.md).
SSP_JACOBI_STD_REL = 0.01
SSP_RUN_STD_REL = 0.03
# libcosim's held inputs and our jacobi master are the same scheme on the same FMUs: over the
# 0.3 s of the speed-event case the forces agree step by step to round-off amplified by the
# stiff contact (50 N/mm); 1e-3 N is far below any physical difference. (Over longer runs a
# dropper that slackens one step apart lets the difference grow to 0.2 N by 0.7 s: there only
# the standard deviation is compared.)
SSP_SAME_SCHEME_ABS_N = 1e-3
# The same archive run twice (copied elsewhere): the same arithmetic, bit for bit in practice.
SSP_REPEAT_ABS_N = 1e-9

# The contact wire between two droppers as form-found (line.contact_wire_shape = "sagging"): a
# tensioned beam sags less than the string's w d^2 / (8 T), by its bending boundary layers of
# length sqrt(EI / T) ~ 0.1 m at both droppers: measured 0.88-0.98 of it on the 4-12 m dropper
# intervals of seed-base and en50318-2002 (0.25 m elements). The window tells the wire's own sag
# from none (0) and from a doubled weight (2).
SAG_BETWEEN_DROPPERS_OF_STRING = (0.85, 1.0)

# "straight": no weight between droppers; what is left is the bending stiffness rounding the
# kinks of a pre-sagged wire at the droppers (0.12 mm on seed-base, 0 on the level en50318-2002),
# against 3-5 mm of sag as form-found.
STRAIGHT_CONTACT_WIRE_ABS_M = 2e-4

# The weight moved to the droppers is the same weight: the form-found lengths differ by the sag's
# stretch (2.6e-7 relative on seed-base).
MOVED_WEIGHT_REL = 1e-5
