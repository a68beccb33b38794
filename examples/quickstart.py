"""Quickstart of the notebook API (docs/api.md): load, run, look, save, open again, plot.

Runs the nominal braking scenario on the reduced plant at 20 km/h with a lower adhesion (a few
seconds), prints the summary with units and the HIL validity, saves the run file, opens it again
(the same RunResult), and writes the run's figures and two signal plots as PNG files.

    .venv/bin/python examples/quickstart.py [OUTPUT_FOLDER]

The output folder is the argument, else $CDSO_TWIN_OUT, else a new temporary folder.
"""

import os
import sys
import tempfile
from pathlib import Path

import cdso_twin


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)

    # 1. a scenario file, validated (overrides: a dict of Python values, dotted or nested)
    sc = cdso_twin.load_scenario(cdso_twin.SCENARIOS_DIR / "nominal_braking.toml")
    res = cdso_twin.run(sc, plant="reduced", overrides={"adhesion.mu_c": 0.06, "test": {"speed_kmh": 20}})

    # 2. status, validity and the summary with units
    print(repr(res))
    print(f"status {res.status}, HIL validity {res.validity or 'not evaluated'}")
    for reason in res.validity_reasons:
        print(f"  - {reason}")
    for key, v in res.summary_with_units().items():
        if not key.startswith(("validity_", "peak_")):
            print(f"  {v.label:<50} {v}")

    # 3. save the run file, open it again: the same result
    path = res.save(out / "quickstart.h5")
    again = cdso_twin.open_run(path)
    assert again == res, again.differences(res)
    print(f"saved {path}; open_run gives the same RunResult")

    # 4. figures (matplotlib Figures, no pyplot): the run's figures and two chosen signals
    pngs = []
    for fig in again.plot() + again.plot("omega_w", "C_s"):
        pngs.append(out / f"quickstart_{fig.get_label()}.png")       # label: the figure's name
        fig.savefig(pngs[-1], dpi=80)
    print(f"wrote {len(pngs)} figures in {out}")


if __name__ == "__main__":
    folder = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("CDSO_TWIN_OUT") or tempfile.mkdtemp(
        prefix="cdso_twin_quickstart_")
    main(Path(folder))
