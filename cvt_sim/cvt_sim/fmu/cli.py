"""``cvt-sim fmu export | bench``: the plant as an FMI 3.0 co-simulation FMU (docs/fmu.md)."""
from __future__ import annotations

import argparse
import json
import sys


def _progress(enabled: bool):
    """A settling progress bar on stderr (tqdm), and its closer."""
    if not enabled:
        return None, lambda: None
    from tqdm import tqdm
    bar = tqdm(total=1000, desc="settling", unit="‰", leave=False, file=sys.stderr)

    def cb(frac: float) -> None:
        k = int(frac * 1000)
        if k > bar.n:
            bar.update(k - bar.n)
    return cb, bar.close


def cmd_export(a: argparse.Namespace) -> int:
    from pathlib import Path
    from ..params import load_config, parse_set_args
    from .export import export_fmu
    overrides = parse_set_args(a.set)
    load_config(a.config, overrides)          # a bad configuration or --set fails here, before any progress bar
    if Path(a.out).suffix != ".fmu":
        raise ValueError(f"--out {a.out}: expected a .fmu file")
    cb, close = _progress(not a.quiet and not a.load_state)
    try:
        r = export_fmu(a.config, a.out, overrides=overrides, load_state=a.load_state, stop_time=a.stop_time,
                       step_size=a.step, progress=cb)
    finally:
        close()
    print(f"cvt-sim fmu export: wrote {r.path} (FMI 3.0 co-simulation, model {r.config}): {r.n_inputs} inputs, "
          f"{r.n_outputs} outputs, {r.n_parameters} parameters; {r.settle}; fmpy validation passed")
    print("  the host needs the cvt_sim environment's Python (docs/fmu.md); e.g. "
          f"python -m fmpy simulate {r.path}")
    return 0


def cmd_bench(a: argparse.Namespace) -> int:
    import tempfile
    from pathlib import Path
    from .bench import measure_overhead, print_report
    from .export import export_fmu
    from ..params import parse_set_args
    with tempfile.TemporaryDirectory(prefix="cvt_fmu_bench_") as tmp:
        fmu = a.fmu
        if fmu is None:
            fmu = Path(tmp) / "cvt_plant.fmu"
            export_fmu(a.config, fmu, overrides=parse_set_args(a.set), load_state=a.load_state)
        r = measure_overhead(fmu, step_s=a.step, blocks=a.blocks, block_sim_s=a.block_seconds)
    if a.json:
        print(json.dumps(r, indent=2))
    else:
        print_report(r)
    return 0


def add_parser(sub) -> None:
    f = sub.add_parser("fmu", help="the plant as an FMI 3.0 co-simulation FMU: export, bench (docs/fmu.md)")
    fs = f.add_subparsers(dest="fmu_command", required=True, metavar="{export,bench}")
    e = fs.add_parser("export", help="build cvt_plant.fmu (settles once and stores the settled state in it)")
    e.add_argument("--config", default="physical_involute", help="shipped set name or YAML file")
    e.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE",
                   help="override a config value (SI); drive.primary_mode / secondary_mode and sheaves.mode decide "
                        "the FMU's inputs")
    e.add_argument("--out", default="cvt_plant.fmu", help="the .fmu to write")
    e.add_argument("--load-state", help="embed this settled state (cvt-sim run --save-state) instead of settling")
    e.add_argument("--stop-time", type=float, default=1.0, help="default experiment's stop time [s]")
    e.add_argument("--step", type=float, default=1e-3, help="default experiment's communication step [s]")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(func=cmd_export)
    b = fs.add_parser("bench", help="FMI layer overhead against Simulator.advance at a 1 ms communication step")
    b.add_argument("--fmu", help="an exported .fmu (default: export --config with --set first)")
    b.add_argument("--config", default="physical_involute")
    b.add_argument("--set", action="append", metavar="SECTION.FIELD=VALUE")
    b.add_argument("--load-state", help="with --config: embed this settled state instead of settling")
    b.add_argument("--step", type=float, default=1e-3, help="communication step [s]")
    b.add_argument("--blocks", type=int, default=40, help="pairs of timed blocks (direct, FMU)")
    b.add_argument("--block-seconds", type=float, default=0.025, help="simulated time per block [s]")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_bench)


if __name__ == "__main__":        # pragma: no cover
    sys.exit("run as: cvt-sim fmu ...")
