"""``road-id evaluate``: every identifier on held-out drives, against ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from road_id.cli.common import add_vehicle, progress_bar, vehicle_arg
from road_id.errors import UserError
from road_id.evaluation.evaluate import evaluate, markdown_table, plan
from road_id.identification import registry


def add(sub: argparse._SubParsersAction) -> None:
    """Register ``road-id evaluate`` on ``sub``."""
    p = sub.add_parser(
        "evaluate",
        help="score every identifier on held-out drives",
        description="Run every identifier on held-out drives (fresh seeds, unseen "
        "speeds and classes, noise levels, with and without roll, the "
        "MuJoCo multibody car) and write JSON, a Markdown table and PNG "
        "plots.",
    )
    add_vehicle(p)
    p.add_argument(
        "--methods",
        default=None,
        help="comma-separated methods (default: all; with --calibration the default and the "
        "model-based ones)",
    )
    p.add_argument(
        "--calibration",
        action="store_true",
        help="instead: cars unlike their book (payload, worn dampers, soft tyres) "
        "identified with and without calibration (docs/calibration.md)",
    )
    p.add_argument("--quick", action="store_true", help="a smaller grid on shorter drives")
    p.add_argument("--out", default="evaluation", help="output directory (default ./evaluation)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Evaluate the methods in ``args``; write JSON, Markdown and plots to ``--out``; return 0."""
    # With --calibration: the default and the model-based identifiers (the costly part is the fit).
    names = registry.names()
    if args.calibration:
        names = tuple(n for n in names if n == registry.DEFAULT or not registry.entry(n).learned)
    default = ",".join(names)
    methods = tuple(m.strip() for m in (args.methods or default).split(",") if m.strip())
    if not methods:
        raise UserError("--methods names no identifier")
    for name in methods:
        registry.entry(name)  # a UserError listing the choices for an unknown name
    vehicle = vehicle_arg(args.vehicle)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create {out}: {exc.strerror}") from None
    if args.calibration:
        return run_calibration(vehicle, methods, args.quick, out)
    with progress_bar(len(plan(methods, args.quick)), "evaluate", "cases") as bar:

        def progress(message: str) -> None:
            if not message.startswith("model"):
                bar.update(1)
            bar.set_postfix_str(message)

        ev = evaluate(vehicle, methods, quick=args.quick, progress=progress, plot_dir=out)
    (out / "evaluation.json").write_text(ev.to_json())
    table = markdown_table(ev)
    (out / "evaluation.md").write_text(table)
    print(table)
    print(f"wrote {out / 'evaluation.json'}, {out / 'evaluation.md'} and estimate_<method>.png")
    return 0


def run_calibration(vehicle, methods: tuple[str, ...], quick: bool, out: Path) -> int:
    """``--calibration``: the calibration cases, written as JSON and Markdown."""
    import json

    from road_id.calibration.evaluation import (
        calibration_cases,
        calibration_table,
        evaluate_calibration,
    )

    with progress_bar(len(calibration_cases(quick)), "evaluate calibration", "cases") as bar:

        def progress(message: str) -> None:
            bar.update(1)
            bar.set_postfix_str(message)

        results = evaluate_calibration(vehicle, methods, quick, progress)
    (out / "calibration.json").write_text(json.dumps([r.as_dict() for r in results], indent=2))
    table = calibration_table(results)
    (out / "calibration.md").write_text(table)
    print(table)
    print(f"wrote {out / 'calibration.json'} and {out / 'calibration.md'}")
    return 0
