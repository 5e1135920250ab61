"""The ``cdmp`` command: parse, call the API, print, exit.

    cdmp solve SCENARIO --out RESULT.json [--method NAME] [--points N] [--time-limit SECONDS]
               [--export-csv FILE [--export-uncertified]] [--debug]
    cdmp demo [--out DIR] [--debug]
    cdmp reproduce --out DIR [--quick] [--only NAME ...] [--debug]
    cdmp sweep SWEEP.yaml --out DIR [--workers N] [--scheduler ADDRESS] [--keep-results] [--debug]
    cdmp --version

Exit codes: 0 the motion is certified; 1 it is not (the result is still written, with its status
and message); 2 invalid input (one line on stderr, nothing written, a previous result at ``--out``
left as it was); 3 an unexpected error, which is a bug in cdmp (two lines on stderr, the traceback
only with ``--debug``; a previous result at ``--out`` is removed, so that it cannot pass for the
result of this run).

``--export-csv FILE`` (robot scenarios only: the columns are joint commands) also writes the motion
for a robot controller, ``t,q1..qd,qd1..qdd`` at 1 kHz, but only for a certified motion unless
``--export-uncertified`` is given; a previous file there is removed when none is written, so that
it cannot pass for this run's motion.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import stat
import sys
import traceback
import warnings
from importlib import resources
from pathlib import Path

from ._output import write_atomic
from .errors import ScenarioError
from .solvers import METHODS

EXIT_CERTIFIED, EXIT_NOT_CERTIFIED, EXIT_INVALID, EXIT_BUG = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # the shell's code for a command ended by SIGINT
DEMO = "wall_hop"
SWEEP_EXTRA = ("dask", "distributed", "pyarrow", "tqdm")


def main(argv=None):
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # --help (0) or a usage error (2), already printed by argparse
        return stop.code
    try:
        with warnings.catch_warnings():
            if not args.debug:
                # numerical warnings of extreme (valid) inputs are not the user's to read: the
                # certificate judges the result, and the status and message report it
                warnings.simplefilter("ignore")
            return args.run(args)
    except ScenarioError as err:
        print(f"cdmp: error: {err}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:  # Ctrl-C: results are written whole or not at all
        print("cdmp: interrupted; no result was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as err:  # noqa: BLE001 -- anything else is a bug in cdmp, not the user's input
        if args.debug:
            traceback.print_exc()
        what = " ".join(f"{type(err).__name__}: {err}".split())
        print(f"cdmp: internal error (a bug in cdmp, please report it): {_clip(what, 200)}", file=sys.stderr)
        if not args.debug:
            print("(run the command again with --debug to see the traceback)", file=sys.stderr)
        return EXIT_BUG


class _Version(argparse.Action):
    """``--version``: the version is read only when asked (``importlib.metadata`` costs every start-up)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from . import __version__

        print(f"cdmp {__version__}")
        parser.exit()


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line (what is wrong, where to look) instead of the full usage text."""

    def error(self, message):
        self.exit(
            EXIT_INVALID, f"{self.prog}: error: {' '.join(message.split())} (see '{self.prog} --help')\n"
        )


def _parser():
    parser = _Parser(
        prog="cdmp",
        description="Constrained DMPs: adapt a demonstrated motion so that its "
        "execution is certified to stay in a safe set.",
    )
    parser.add_argument("--version", action=_Version, help="show the version and exit")
    parser.set_defaults(debug=False)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument(
        "--debug",
        action="store_true",
        help="on an internal error, print the traceback; show numerical warnings",
    )
    commands = parser.add_subparsers(required=True, metavar="COMMAND")

    solve = commands.add_parser(
        "solve", parents=[common], help="solve a scenario file and write the result as JSON"
    )
    solve.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file")
    solve.add_argument("--out", required=True, metavar="RESULT.json", help="result file to write")
    solve.add_argument("--method", choices=METHODS, help="solver (default: the scenario's, else exact)")
    solve.add_argument("--points", type=_n_points, metavar="N", help="solver grid size")
    solve.add_argument(
        "--time-limit",
        type=_seconds,
        metavar="SECONDS",
        help="stop solving after this long (default: the scenario's, else 10 s for "
        "exact, 60 s for collocation)",
    )
    solve.add_argument(
        "--export-csv",
        metavar="FILE",
        help="robot scenarios: also write t,q1..,qd1.. at 1 kHz for a joint controller "
        "(only if the motion is certified)",
    )
    solve.add_argument(
        "--export-uncertified",
        action="store_true",
        help="write --export-csv even when the motion is not certified",
    )
    solve.set_defaults(run=_solve)

    demo = commands.add_parser(
        "demo", parents=[common], help="solve the bundled wall-hop example, write a figure"
    )
    demo.add_argument("--out", default="cdmp-demo", metavar="DIR", help="output folder (./cdmp-demo)")
    demo.set_defaults(run=_demo)

    reproduce = commands.add_parser("reproduce", parents=[common], help="run the paper's experiments")
    reproduce.add_argument("--out", required=True, metavar="DIR", help="output folder")
    reproduce.add_argument("--quick", action="store_true", help="a fast subset")
    reproduce.add_argument(
        "--experiments",
        metavar="DIR",
        default=None,
        help="folder of the experiments' scenario files (default: the copy installed with cdmp)",
    )
    reproduce.add_argument(
        "--only",
        nargs="+",
        metavar="NAME",
        help="run only these experiments (e.g. chess panda_block_stacking; default: all, the robot "
        "ones where the robots extra is installed)",
    )
    reproduce.set_defaults(run=_reproduce)
    _add_sweep(commands)
    return parser


def _add_sweep(commands):
    sweep = commands.add_parser(
        "sweep",
        help="solve a sweep of scenario variants in parallel (Dask), write a table, a figure and a summary",
    )
    sweep.add_argument("sweep", metavar="SWEEP.yaml", help="sweep file: a base scenario and what to vary")
    sweep.add_argument(
        "--out", required=True, metavar="DIR", help="output folder (resumed if it has a table)"
    )
    sweep.add_argument(
        "--workers",
        type=_at_least(int, 0),
        default=os.cpu_count() or 1,
        metavar="N",
        help="worker processes of the local Dask cluster (default: the number of cores; "
        "0: solve in this process, without Dask)",
    )
    sweep.add_argument(
        "--scheduler", metavar="ADDRESS", help="use an existing Dask cluster (tcp://host:port)"
    )
    sweep.add_argument(
        "--keep-results", action="store_true", help="write each result as DIR/results/HASH.json"
    )
    sweep.add_argument(
        "--time-limit",
        type=_at_least(float, 0, strict=True),
        metavar="SECONDS",
        help="seconds per variant (default: the sweep file's, else the scenario's)",
    )
    sweep.add_argument(
        "--chunk",
        type=_at_least(int, 1),
        default=16,
        metavar="N",
        help="variants per task and warm-start chain (default 16; the table depends on it)",
    )
    sweep.set_defaults(run=_sweep)


def _at_least(kind, low, strict=False):
    """An argparse type: a ``kind`` (int or float) >= ``low`` (> if ``strict``), finite."""

    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        if not (value > low if strict else value >= low) or not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} {low}, got {text}")
        return value

    return parse


def _n_points(text):
    from .scenario import N_POINTS_RANGE

    lo, hi = N_POINTS_RANGE
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not lo <= n <= hi:
        raise argparse.ArgumentTypeError(f"must be between {lo} and {hi}, got {n}")
    return n


def _seconds(text):
    try:
        seconds = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not (math.isfinite(seconds) and seconds > 0):
        raise argparse.ArgumentTypeError(f"must be > 0 seconds, got {text}")
    return seconds


# ---------------------------------------------------------------------------------- commands
def _solve(args):
    # imported once a command runs: NumPy, CasADi, pydantic and YAML are not needed for --help
    from .scenario import load_scenario

    out = _result_file(args.out)  # before any work: a solve must not be lost to a bad --out
    export = _export_file(args, out)
    try:
        scenario = load_scenario(args.scenario)
        _refuse_inputs(out, scenario.inputs)
        if export is not None:
            _refuse_inputs(export, scenario.inputs)
            if scenario.robot is None:
                raise ScenarioError(
                    "--export-csv",
                    "is for robot scenarios (its columns are joint "
                    "commands); this scenario has no robot: block",
                )
        result = scenario.solve(args.method, args.points, args.time_limit)
        if export is not None and (result.certified or args.export_uncertified):
            write_atomic(export, lambda tmp: _write_controller_csv(tmp, result))
        elif export is not None:
            _remove_stale(export)
        write_atomic(out, lambda tmp: tmp.write_text(result.to_json(indent=1)))
    except ScenarioError:
        raise
    except Exception:
        _remove_stale(out)
        if export is not None:
            _remove_stale(export)
        raise
    code = _report(result, Path(args.out))
    if export is not None and not (result.certified or args.export_uncertified):
        print(
            f"--export-csv {args.export_csv} not written: the motion is not certified "
            "(--export-uncertified writes it anyway)",
            file=sys.stderr,
        )
    elif export is not None:
        print(f"controller samples: {args.export_csv}")
    return code


CONTROL_RATE = 1000.0
"""Samples per second of ``--export-csv``, a joint controller's usual rate."""


def _export_file(args, out):
    if args.export_csv is None:
        if args.export_uncertified:
            raise ScenarioError("--export-uncertified", "needs --export-csv FILE")
        return None
    export = _result_file(args.export_csv)
    if export == out:
        raise ScenarioError("--export-csv", "names the same file as --out; write them to two files")
    return export


def _write_controller_csv(path, result):
    import numpy as np

    t, q, qd, _ = result.control_samples(CONTROL_RATE)
    d = q.shape[1]
    header = ",".join(["t"] + [f"q{j + 1}" for j in range(d)] + [f"qd{j + 1}" for j in range(d)])
    # 1 ms steps and 1e-9 rad: a controller's resolution, exact times
    with path.open("w") as f:
        np.savetxt(
            f,
            np.column_stack([t, q, qd]),
            delimiter=",",
            header=header,
            comments="",
            fmt=["%.3f"] + ["%.9f"] * (2 * d),
        )


def _demo(args):
    from .scenario import load_scenario

    with resources.as_file(resources.files("cdmp") / "examples" / f"{DEMO}.yaml") as path:
        scenario = load_scenario(path)
    result = scenario.solve()
    out = Path(args.out)
    figure = out / f"{DEMO}.png"
    from .plot import plot_result  # matplotlib is slow to import and only this command draws

    write_atomic(figure, lambda tmp: plot_result(result, scenario.problem, scenario.demonstration, tmp))
    print(f"figure: {figure}")
    write_atomic(out / f"{DEMO}.json", lambda tmp: tmp.write_text(result.to_json(indent=1)))
    return _report(result, out / f"{DEMO}.json")


BASELINES_EXTRA = ("movement_primitives", "pytransform3d")
"""Packages of the ``baselines`` extra, which ``cdmp reproduce`` needs and a core install lacks."""


def _reproduce(args):
    missing = [name for name in BASELINES_EXTRA if importlib.util.find_spec(name) is None]
    if missing:
        print(
            f"cdmp: error: cdmp reproduce runs the baselines, which need {', '.join(missing)}: "
            "pip install 'cdmp[baselines]'",
            file=sys.stderr,
        )
        return EXIT_INVALID
    from .reproduce import main as reproduce  # the experiments load much more than a solve needs

    return (
        reproduce(Path(args.out), args.quick, args.experiments, args.only) or 0
    )  # main may return an exit code, or None


def _sweep(args):
    try:
        from .sweep.run import main as sweep  # Dask and pyarrow: the optional extra cdmp[sweep]
    except ImportError as err:
        if (err.name or "").split(".")[0] not in SWEEP_EXTRA:
            raise
        print(f"cdmp: error: cdmp sweep needs {err.name}: pip install 'cdmp[sweep]'", file=sys.stderr)
        return EXIT_INVALID
    return sweep(args)


# ---------------------------------------------------------------------------------- output
def _report(result, out):
    """Print the one-line summary (and why, if not certified); return the exit code."""
    cert, solver = result.certificate, result.solver
    how = (
        "the nominal motion as demonstrated (no perturbation needed)"
        if solver.get("iterations") == 0 and not result.zeta.any()
        else f"{solver.get('n_points')} points and {solver.get('iterations')} iterations"
    )
    print(
        f"{result.status}: min h = {cert.min_h:.4g} m (proved >= {cert.lower_bound:.4g} m), "
        f"{result.timing['total_s']:.2f} s, {solver.get('method')} with {how} -> {out}"
    )
    if result.certified:
        return EXIT_CERTIFIED
    # the result file holds the whole message; a terminal gets its start
    print(f"not certified: {_clip(' '.join(str(result.message).split()), 400)}", file=sys.stderr)
    return EXIT_NOT_CERTIFIED


def _result_file(text):
    """The file ``--out`` names, with symlinks followed; refused unless it is a regular file or
    absent, with an existing folder (or one that can be created) in which cdmp may write.

    Returns
    -------
    Path
        The resolved path: a symlink at ``--out`` stays a link, the file it points to is replaced.
    """
    if not text:
        raise ScenarioError("--out", "is empty; it must name the result file")
    if "\0" in text:
        raise ScenarioError("--out", "is not a file name: it contains a NUL character")
    if text.endswith(("/", os.sep)) or Path(text).name in ("", ".", ".."):
        raise ScenarioError(text, "is a folder; --out must name the result file")
    path = Path(os.path.realpath(text))
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as err:
        raise ScenarioError(text, f"cannot be written ({err.strerror or err})") from None
    if mode is not None and stat.S_ISDIR(mode):
        raise ScenarioError(text, "is a folder; --out must name the result file")
    if mode is not None and not stat.S_ISREG(mode):
        raise ScenarioError(
            text,
            "is not a regular file (a device, pipe or socket); results are written to regular files only",
        )
    if mode is not None and not os.access(path, os.W_OK):
        raise ScenarioError(text, "cannot be written (it is read-only)")
    folder = path.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise ScenarioError(text, f"cannot be written ({folder} is not a folder)")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ScenarioError(text, f"cannot be written (no permission to write in {folder})")
    return path


def _refuse_inputs(out, inputs):
    """Refuse a result file that is one of the files the scenario was read from."""
    for path in inputs:
        if os.path.realpath(path) == str(out) or (out.exists() and os.path.samefile(path, out)):
            raise ScenarioError(out, f"is an input of the scenario ({path}); write the result elsewhere")


def _remove_stale(out):
    """A run that ends in an internal error removes the previous result at ``out``: it must not
    pass for this run's (invalid input, exit 2, leaves it: nothing was attempted)."""
    try:
        if out.is_file():
            out.unlink()
    except OSError:
        pass  # the exit code still says that no result was written


def _clip(text, n):
    return text if len(text) <= n else text[: n - 3] + "..."


if __name__ == "__main__":
    sys.exit(main())
