"""The car-body FMU's variable table (the vehicle of the two-way example, examples/vehicle/).

A rigid car body of mass m on its secondary suspension (spring k, damper c), excited by the
vertical track irregularity w(x) under it (a sum of up to ``MAX_SINES`` sines along the
track) and loaded by the pantograph on its roof (input ``F_base``, downward positive):

    m z'' + c (z' − w') + k (z − w) = −(F_base − static_load)
    w(x) = Σ A_i sin(2π x / λ_i + φ_i),   w' = speed · dw/dx,   x = x0 + ∫ speed dt

The speed is ``train_speed``, or a piecewise-linear profile v(t) (``n_profile`` points
``profile_t_i``, ``profile_v_i``, constant beyond the last; x integrated exactly, as
``numerics.kinematics.Motion``).

z is measured from the static equilibrium of the body on the level track under its weight
and ``static_load`` (the pantograph's static F_base); it starts at z = w(x0), z' = w'(x0)
(at rest on the track, in equilibrium with ``static_load``, whatever the F_base input).  ``rigid = 1``: the body follows the
track (z = w, z' = w'), e.g. a motionless roof with all amplitudes 0.  The roof point of the
pantograph moves with the body (no pitch): outputs ``z_base``, ``v_base`` and ``speed`` go
to the pantograph's inputs of the same names.  C: fmu_src/carbody/.
"""
from __future__ import annotations

from fmu_builder.build import ModelSpec, Variable
from pantograph_model.design import en50318_pantograph
from pantograph_model.model import GRAVITY, SUBSTEP_TOLERANCE

__all__ = ["MAX_SINES", "MAX_PROFILE", "STATIC_LOAD", "VARIABLES", "SPEC", "variables"]

MAX_SINES = 4
MAX_PROFILE = 16          # points of the speed profile


def _en50318_static_base_force() -> float:
    """F_base of the EN 50318 pantograph at its reference equilibrium: F_static + g·Σm."""
    d = en50318_pantograph()
    w = 0.0
    for m in d.masses:
        w += m
    return d.static_force + GRAVITY * w


STATIC_LOAD = _en50318_static_base_force()


def variables() -> list[Variable]:
    out = [
        Variable("mass", "Real", "parameter", "fixed", "Car-body mass carried by the secondary suspension",
                 start=30000.0, unit="kg", min=0.0),
        Variable("stiffness", "Real", "parameter", "fixed",
                 "Secondary suspension stiffness; with beta < gamma/2 at most mass/internal_step^2/(gamma/2 - beta) "
                 "(Fox-Goodwin: 6 mass/h^2, accepted), the limit of Newmark's stability (refused above it)",
                 start=1.2e6, unit="N/m", min=0.0),
        Variable("damping", "Real", "parameter", "fixed", "Secondary suspension damping",
                 start=6.0e4, unit="N.s/m", min=0.0),
        Variable("static_load", "Real", "parameter", "fixed",
                 "Static roof load the equilibrium z = 0 includes: the pantograph's static F_base "
                 "(default: the EN 50318 pantograph, 120 N + 9.81 m/s2 * 22.2 kg)", start=STATIC_LOAD, unit="N"),
        Variable("rigid", "Integer", "parameter", "fixed",
                 "1: rigid suspension, the body follows the track irregularity (z = w); 0: sprung body",
                 start=0, min=0, max=1),
        Variable("train_speed", "Real", "parameter", "fixed", "Running speed (constant; without a profile)",
                 start=300 / 3.6, unit="m/s", min=0.0),
        Variable("n_profile", "Integer", "parameter", "fixed",
                 f"Points of the speed profile (0: constant train_speed; 2..{MAX_PROFILE}: v(t) linear between "
                 "the points (profile_t_i, profile_v_i), constant beyond the last, x = x0 + integral of v)",
                 start=0, min=0, max=MAX_PROFILE),
        Variable("x0", "Real", "parameter", "fixed", "Position of the pantograph along the track at t = 0",
                 start=0.0, unit="m"),
        Variable("internal_step", "Real", "parameter", "fixed",
                 "Internal Newmark step (communication steps are cut into steps of this size)", start=1e-3,
                 unit="s"),
        Variable("beta", "Real", "parameter", "fixed", "Newmark beta, in (0, 0.5]", start=0.25),
        Variable("gamma", "Real", "parameter", "fixed", "Newmark gamma, in [0.5, 1] (below 1/2 the scheme amplifies at any step)", start=0.5),
    ]
    for i in range(1, MAX_SINES + 1):
        out.append(Variable(f"amplitude_{i}", "Real", "parameter", "fixed",
                            f"Track irregularity: amplitude of sine {i}, in [-1, 1] m", start=0.0, unit="m", group="A"))
    for i in range(1, MAX_SINES + 1):
        out.append(Variable(f"wavelength_{i}", "Real", "parameter", "fixed",
                            f"Track irregularity: wavelength of sine {i} (> 0; in [0.01, 1e5] m if its amplitude is not 0)", start=100.0, unit="m", group="L"))
    for i in range(1, MAX_SINES + 1):
        out.append(Variable(f"phase_{i}", "Real", "parameter", "fixed",
                            f"Track irregularity: phase of sine {i} [rad]", start=0.0, group="phi"))
    for i in range(1, MAX_PROFILE + 1):
        out.append(Variable(f"profile_t_{i}", "Real", "parameter", "fixed",
                            f"Speed profile: time of point {i} (the first is 0, ascending)", start=0.0, unit="s",
                            group="pt"))
    for i in range(1, MAX_PROFILE + 1):
        out.append(Variable(f"profile_v_{i}", "Real", "parameter", "fixed",
                            f"Speed profile: speed at point {i} (> 0)", start=300 / 3.6, unit="m/s", group="pv"))
    out += [
        Variable("F_base", "Real", "input", "continuous",
                 "Force of the pantograph on the roof, downward positive (pantograph.F_base)",
                 start=STATIC_LOAD, unit="N"),
        Variable("z_base", "Real", "output", "continuous",
                 "Roof (pantograph base) displacement, upward from the static equilibrium", unit="m",
                 dependencies=()),
        Variable("v_base", "Real", "output", "continuous", "Roof (pantograph base) velocity", unit="m/s",
                 dependencies=()),
        Variable("a_base", "Real", "output", "continuous", "Roof acceleration", unit="m/s2", dependencies=()),
        Variable("speed", "Real", "output", "continuous", "Running speed (to pantograph.speed)", unit="m/s",
                 dependencies=()),
        Variable("x", "Real", "output", "continuous", "Position along the track: x0 + speed t", unit="m",
                 dependencies=()),
        Variable("z_track", "Real", "output", "continuous", "Track irregularity w(x) under the body", unit="m",
                 dependencies=()),
    ]
    return out


VARIABLES = tuple(variables())

SPEC = ModelSpec(
    name="carbody",
    description="Car body on its secondary suspension, excited by a vertical track irregularity "
                "(sum of sines), loaded by the pantograph force on its roof",
    variables=VARIABLES,
    default_experiment={"startTime": 0.0, "stopTime": 1.0, "stepSize": 1e-3},
    constants={"SUBSTEP_TOLERANCE": SUBSTEP_TOLERANCE},
)
