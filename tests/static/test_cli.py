"""``cvt-sim static``: files for a reduced sweep, and clear errors for bad arguments."""
import csv

import pytest

from cvt_sim.static import cli
from cvt_sim.static.figures import FIGURE_FILES

REDUCED = ["static", "--rb", "0,56.2327e-3,75e-3", "--radius", "34.9e-3:44e-3:9e-3", "--steps", "5"]


def test_reduced_sweep_writes_csv_and_six_figures(tmp_path, capsys):
    out = tmp_path / "static"
    rc = cli.run(REDUCED + ["--out", str(out)])
    assert rc == 0
    with (out / cli.SOLVES_CSV).open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 * 2 * 5
    assert all(r["converged"] == "1" for r in rows)
    assert all(float(r["residual_norm_m"]) <= 1e-10 for r in rows)
    with (out / cli.SUMMARY_CSV).open() as f:
        summary = list(csv.DictReader(f))
    assert len(summary) == 6
    assert {"dh_m", "incidence_rad", "element5_amplitude_m", "max_residual_m"} <= set(summary[0])
    for name in FIGURE_FILES.values():
        png = out / name
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "wrote" in capsys.readouterr().out


def test_parser_wiring_for_the_main_cli(tmp_path):
    """The subcommand sets ``func`` so that ``cvt-sim`` can dispatch ``args.func(args)``."""
    args = cli.build_parser().parse_args(["static", "--out", str(tmp_path)])
    assert args.func is cli.main
    assert args.rb == cli.DEFAULT_RB and args.radius == cli.DEFAULT_RADIUS


@pytest.mark.parametrize("argv, needle", [
    (["--rb=-1e-3"], "--rb"),
    (["--rb", "-0.001"], "--rb"),
    (["--rb", "0,,75e-3"], "--rb: malformed"),
    (["--rb", "abc"], "--rb"),
    (["--radius", "40e-3:30e-3:1e-3"], "--radius: empty range"),
    (["--radius", "30e-3:40e-3"], "--radius: malformed"),
    (["--radius", "30e-3:40e-3:0"], "--radius: step"),
    (["--radius", "3e-3"], "--radius"),
    (["--radius", "0.5"], "cannot be wrapped"),
    (["--steps", "1"], "--steps"),
    (["--config", "no_such_config"], "no_such_config"),
])
def test_bad_arguments_exit_2_with_a_clear_message(tmp_path, capsys, argv, needle):
    rc = cli.run(["static", "--out", str(tmp_path / "o")] + argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("cvt-sim static: error: ")
    assert needle in err
    assert "Traceback" not in err
    assert not (tmp_path / "o" / cli.SOLVES_CSV).exists()


def test_argparse_level_errors_also_exit_2(tmp_path, capsys):
    """``--rb -1e-3`` looks like an option to argparse: it still exits 2 with a message, no traceback."""
    with pytest.raises(SystemExit) as exc:
        cli.run(["static", "--out", str(tmp_path), "--rb", "-1e-3"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "cvt-sim static: error: argument --rb" in err and "Traceback" not in err
