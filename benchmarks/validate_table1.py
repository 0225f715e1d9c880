"""Table 1 and Fig. 3 of the paper (section 3.1) with this project's solvers: docs/validation.md.

    .venv/bin/python benchmarks/validate_table1.py                 # everything (hours on 2 cores)
    .venv/bin/python benchmarks/validate_table1.py --ppw 25 50 --cases 1 2
    .venv/bin/python benchmarks/validate_table1.py --report-only   # rewrite the report from
                                                                   # the runs already made

Each run is a real coupled run, ``mbs-server run`` with its embedded local worker, of
cases/paper_case{1,2,3}_*.yaml at a resolution of 25, 50 or 100 particles per channel width
(``fluid.dx = b / ppw``), for each fluid variant:

* ``sph-ff``: ``scheme: paper``, the paper's model, force fields (eq. 7-8) on the cell and
  the walls;
* ``sph-dwrc-tv``: ``scheme: accurate``, the default (docs/sph.md, "Schemes");
* ``sph-ff-tc``: the same with the viscous traction the Morris term misses on the moving
  cell (``traction_correction``, docs/sph.md);
* ``sph-dummy``: the cell as dummy particles (``solid_model: dummy``, Adami et al. 2012)
  with the traction correction, the walls force fields;
* ``sph-dw``, ``sph-dwr``, ``sph-dwc``, ``sph-dwc-tv``: the ablations between the two schemes
  (VARIANTS);
* ``lbm``: the lattice Boltzmann reference worker, when its cases (cases/lbm_case*.yaml) exist.

Results go to ``results/validation/<variant>_case<k>_<ppw>.h5`` with a summary JSON beside;
an existing complete run of the same case text is reused unless ``--rerun``. The report
(docs/validation.md) and its figures (docs/figures/validation_*.png) are made from the runs.
Steady values (cases 1 and 2) are averages over the second half of the run, with the standard
error of 8 block means and the drift between the window's halves.

This file holds the variants (each a ``scheme`` preset of the fluid map plus explicit
overrides) and the command line; beside it, table1_runs.py makes and records the runs,
table1_report.py writes the report from them, with the figures of table1_figures.py and the
prose of table1_text.py. The reference values are in fsi_common/table1_reference.py.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from table1_report import report  # noqa: E402
from table1_runs import SUMMARY, adopt, is_complete, run_one  # noqa: E402

from mbs_server import table1  # noqa: E402


def variant(
    label: str,
    scheme: str | None = None,
    *,
    pruned: bool = False,
    files: dict | None = None,
    body: dict | None = None,
    **overrides,
) -> dict:
    """A fluid variant: a boundary-model preset of the SPH fluid map (``scheme``, one of
    sph_client.config.PRESETS) plus explicit overrides of its keys. Its ``fluid`` is what goes
    on top of the case file's fluid map: ``{"scheme": scheme, **overrides}`` ({} for the
    lattice Boltzmann variants, whose fluid comes whole from ``files``, and for pruned ones).
    ``files``: case number -> case file (instead of cases/paper_case*); ``body``: keys set on
    every body of the case."""
    v = {
        "label": label,
        "scheme": scheme,
        "overrides": overrides,
        "fluid": {"scheme": scheme, **overrides} if scheme and not pruned else {},
    }
    if pruned:
        v["pruned"] = True
    if files:
        v["files"] = files
    if body:
        v["body"] = body
    return v


# The variants: each a preset of the fluid map (sph_client.config.PRESETS: "paper", the case
# files' own; "accurate", the default) and the overrides that make the ablations between them.
# "pruned": variants whose keys were removed from the fluid map (background pressure,
# density diffusion, Morris's no-slip rule) or that lost to a neighbour (tv4k); their last
# numbers stay in docs/validation.md, and they can be reported but no longer run.
DUMMY_BOTH = {"solid_model": "dummy", "wall_model": "dummy", "traction_correction": True}
LBM_FILES = {
    1: "lbm_case1_rotating_cell.yaml",
    2: "lbm_case2_fixed_cell.yaml",
    3: "lbm_case3_free_cell.yaml",
    4: "lbm_case4_deformable_cell.yaml",
}
VARIANTS = {
    "sph-ff": variant("SPH, scheme paper: force fields (the paper's model)", "paper"),
    "sph-dwrc-tv": variant(
        "SPH, scheme accurate (the default): dummy-particle cell "
        "(mirror-point no slip, viscous reactions at the pair midpoints) "
        "and walls, traction correction, transport velocity",
        "accurate",
    ),
    "sph-pack": variant(
        "SPH, scheme accurate with the initial particles packed around the cell "
        "(initial.pack; docs/sph.md, 'Packing')",
        "accurate",
        initial={"pack": True},
    ),
    "sph-ff-tc": variant(
        "SPH, force fields with the traction correction", "paper", traction_correction=True
    ),
    "sph-dummy": variant(
        "SPH, dummy-particle cell with the traction correction",
        "paper",
        solid_model="dummy",
        traction_correction=True,
    ),
    "sph-dw": variant(
        "SPH, dummy-particle cell and walls, traction correction", "paper", **DUMMY_BOTH
    ),
    "sph-dwr": variant(
        "SPH, dummy-particle cell (no slip by mirror points) and walls, traction correction",
        "paper",
        **DUMMY_BOTH,
        no_slip="mirror",
    ),
    "sph-dwc": variant(
        "SPH, dummy-particle cell (viscous reactions at the pair midpoints) "
        "and walls, traction correction",
        "paper",
        **DUMMY_BOTH,
        midpoint_torque=True,
    ),
    "sph-dwc-tv": variant(
        "SPH, dummy-particle cell (viscous reactions at the pair "
        "midpoints) and walls, traction correction, transport velocity "
        "(p_transport 4000 Pa)",
        "paper",
        **DUMMY_BOTH,
        midpoint_torque=True,
        p_transport=4000.0,
    ),
    "sph-dummy-dd": variant(
        "SPH, dummy-particle cell, traction correction, density diffusion (delta = 0.1)",
        pruned=True,
    ),
    "sph-ff-pb": variant("SPH, force fields, background pressure 450 Pa", pruned=True),
    "sph-dummy-pb": variant(
        "SPH, dummy-particle cell, traction correction, background pressure 450 Pa", pruned=True
    ),
    "sph-dw-pb": variant(
        "SPH, dummy-particle cell and walls, traction correction, background pressure 450 Pa",
        pruned=True,
    ),
    "sph-dw-tv4k": variant(
        "SPH, dummy-particle cell and walls, traction correction, "
        "transport velocity (p_transport 4000 Pa)",
        pruned=True,
    ),
    "sph-dwm-pb": variant(
        "SPH, dummy-particle cell and walls with Morris's no-slip rule, "
        "traction correction, background pressure 450 Pa",
        pruned=True,
    ),
    "lbm": variant("IB-LB (this project)", files=LBM_FILES),
    "lbm-elastic": variant(
        "IB-LB, deformable cell without material damping (case 4)",
        files={4: LBM_FILES[4]},
        body={"damping": 0.0},
    ),
}


def case_dict(name: str, case: int, ppw: int, end: float | None) -> dict | None:
    """The case dictionary of variant ``name`` for paper case ``case`` at ``ppw`` per width
    (None when the variant has no file for that case)."""
    v = VARIANTS[name]
    if v.get("pruned"):
        raise SystemExit(
            f"variant {name} was pruned (its keys are gone from the fluid "
            "map); its last numbers are in docs/validation.md"
        )
    files = v.get("files")
    if files:
        if case not in files or not (ROOT / "cases" / files[case]).exists():
            return None
        d = table1.case_variant(case, ppw, v["fluid"], end, filename=files[case])
    else:
        d = table1.case_variant(case, ppw, v["fluid"], end)
    for b in d["bodies"]:
        b.update(v.get("body", {}))
    return d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ppw", type=int, nargs="+", default=[25, 50, 100])
    ap.add_argument("--cases", type=int, nargs="+", default=[1, 2, 3, 4], choices=[1, 2, 3, 4])
    ap.add_argument(
        "--variants",
        nargs="+",
        default=["sph-ff", "sph-dwrc-tv", "lbm"],
        choices=[v for v in VARIANTS if not VARIANTS[v].get("pruned")],
        help="sph-dwrc-tv is the accurate scheme (the default), sph-ff the paper's",
    )
    ap.add_argument("--end", type=float, default=None, help="end time (s) instead of the case's")
    ap.add_argument("--results", default=str(ROOT / "results" / "validation"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "validation.md"))
    ap.add_argument("--figures", default=str(ROOT / "docs" / "figures"))
    ap.add_argument("--rerun", action="store_true", help="run again even if a result exists")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument(
        "--adopt",
        nargs=2,
        metavar=("DIR", "VARIANT"),
        help="register the complete runs DIR/case<k>_<ppw>.h5 as VARIANT",
    )
    ap.add_argument(
        "--merge", metavar="DIR", help="add the runs of another results folder (its summary.json)"
    )
    a = ap.parse_args(argv)
    outdir = Path(a.results)
    outdir.mkdir(parents=True, exist_ok=True)
    sfile = outdir / SUMMARY
    summary = json.loads(sfile.read_text()) if sfile.exists() else {}
    if a.adopt:
        adopt(Path(a.adopt[0]), a.adopt[1], summary)
        sfile.write_text(json.dumps(summary, indent=1))
    if a.merge:
        other = json.loads((Path(a.merge) / SUMMARY).read_text())
        summary.update(
            {k: e for k, e in other.items() if e.get("failed") or is_complete(Path(e["h5"]))}
        )
        sfile.write_text(json.dumps(summary, indent=1))
    if not a.report_only and not a.adopt and not a.merge:
        for v in a.variants:
            for case in a.cases:
                for n in a.ppw:
                    d = case_dict(v, case, n, a.end)
                    if d is not None:
                        run_one(v, d, case, n, outdir, a.rerun, summary)
                    sfile.write_text(json.dumps(summary, indent=1))
    all_ppw = sorted({e["ppw"] for e in summary.values() if not e.get("failed")})
    all_var = [v for v in VARIANTS if any(e["variant"] == v for e in summary.values())]
    cmd = "python benchmarks/validate_table1.py " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    report(summary, all_var, all_ppw, Path(a.out), Path(a.figures), cmd.strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
