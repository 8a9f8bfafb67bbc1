"""The static elasticity along a span of the stitched and the unstitched catenary, one figure
(docs/physics.md section 13, "Static elasticity"; issue 22, item 8).

    python scripts/elasticity_curves.py [--out docs/figures/elasticity_stitched.png]

The first 5 spans of en50318_300 and of bench55_320 at 0.5 m elements, their middle span
(span 3), each plain and with a stitch wire of 18 m at 3 kN, 0.31 kg/m ([likely] Re 330-like,
the one of tests/test_elasticity.py), at the command's default test force of 100 N
(``catenary_model.elasticity``: the model's own stiffness, droppers slack beyond their static
tension).  Prints e_max, e_min and the non-uniformity of each, and draws e(x).
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from catenary_model.design import StitchWire  # noqa: E402
from catenary_model.discretise import discretise  # noqa: E402
from catenary_model.elasticity import elasticity, span_points  # noqa: E402
from scenarios.scenario import load_scenario  # noqa: E402

STITCH = StitchWire(18.0, 3000.0, 0.31)
CATENARIES = {"en50318_300": "EN 50318 (60 m spans, 16/20 kN)", "bench55_320": "benchmark-like (55 m, 16/22 kN, pre-sag)"}


def curves(name: str):
    """(plain, stitched) Elasticity of the middle span of the scenario's first 5 spans."""
    c = load_scenario(ROOT / "scenarios" / f"{name}.toml").catenary
    c = replace(c, span_lengths=c.span_lengths[:5], dropper_positions=c.dropper_positions[:5],
                contact_presag=c.contact_presag[:5], element_length=0.5)
    out = []
    for d in (c, replace(c, stitch_wire=STITCH)):
        s = discretise(d)
        out.append((elasticity(s, span_points(s, 2)), s.support_x))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "elasticity_stitched.png")
    a = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(CATENARIES), figsize=(11, 4), sharey=True)
    print(f"{'catenary':<44} {'':<9} {'e_max':>7} {'e_min':>7} {'u [%]':>6}   (mm/N, middle span of 5, 100 N)")
    for ax, (name, label) in zip(axes, CATENARIES.items()):
        for (el, sup), kind, style in zip(curves(name), ("plain", "stitched"), ("-", "-")):
            x0 = el.x[0]
            ax.plot(el.x - x0, 1e3 * el.elasticity, style, lw=1.4,
                    label=f"{kind}: u = {el.uniformity_percent:.1f} %")
            print(f"{label:<44} {kind:<9} {1e3 * el.e_max:7.3f} {1e3 * el.e_min:7.3f} {el.uniformity_percent:6.1f}")
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("position in the span from its left support [m]")
        ax.grid(True, alpha=0.5)
        ax.legend(fontsize=8, loc="lower center")
    axes[0].set_ylabel("static elasticity e(x) [mm/N]")
    fig.suptitle("Elasticity along the middle span, plain and with an 18 m / 3 kN stitch wire "
                 "(python scripts/elasticity_curves.py)", fontsize=10)
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print(f"figure: {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
