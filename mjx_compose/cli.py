"""`mjx-compose`: the command line. Every subcommand prints a human summary, or one
JSON object with `--json`, and exits 2 with a one-line reason on bad input."""

from __future__ import annotations

import argparse
import json
import sys

from mjx_compose.errors import UserError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse prints usage + message)
        raise UserError(f"{self.prog}: {message}")


def _emit(args, payload: dict, text: str) -> None:
    print(json.dumps(payload) if args.json else text)


def cmd_models(args) -> int:
    from mjx_compose.model import MODEL_NAMES, load_model

    names = [args.model] if args.model else list(MODEL_NAMES)
    summaries = {n: load_model(n).summary() for n in names}
    lines = [f"{'model':<10}{'DOF':>5}{'mass (kg)':>12}{'actuators':>11}{'contact pairs':>15}"]
    for s in summaries.values():
        lines.append(f"{s['name']:<10}{s['dof']:>5}{s['total_mass_kg']:>12.2f}"
                     f"{s['actuators']:>11}{s['contact_pairs']:>15}")
    _emit(args, {"models": summaries}, "\n".join(lines))
    return 0


def cmd_run(args) -> int:
    from mjx_compose import single
    result = single.run_controller(args.model, args.controller, args.seconds,
                                   args.push_force, args.push_direction, args.push_start,
                                   args.push_duration)
    text = (f"{args.model}/{args.controller}: {args.seconds:.1f} s, push "
            f"{args.push_force:.0f} N for {args.push_duration:.2f} s toward "
            f"{args.push_direction:.0f} deg -> {'upright' if result['upright'] else 'fell'}"
            f", expected performance {'held' if result['expected_held'] else 'failed'}"
            f", post-conditions {'hold' if result['post'] else 'do not hold'} at the end"
            f" ({result['wall_s']:.1f} s wall)")
    _emit(args, result, text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mjx-compose", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("models", help="list the models with DOF count and total mass")
    p.add_argument("--model", help="only this model")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_models)

    p = sub.add_parser("run", help="run one controller on one figure, optionally pushed")
    p.add_argument("--model", default="planar")
    p.add_argument("--controller", default="balance")
    p.add_argument("--seconds", type=float, default=4.0)
    p.add_argument("--push-force", type=float, default=0.0, help="N, on the pelvis")
    p.add_argument("--push-direction", type=float, default=0.0,
                   help="degrees in the ground plane, 0 = forward (+x), 90 = left")
    p.add_argument("--push-start", type=float, default=0.5)
    p.add_argument("--push-duration", type=float, default=0.2)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_run)
    return parser


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except UserError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
