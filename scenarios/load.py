#!/usr/bin/env python3
"""4 kg load tests of Table 6 and Figs. 10-13: the tube at the wrist, 140 or 260 N, IPSMC-LESO.

python scenarios/load.py --joint shoulder --target 260 --save shoulder_4kg.rrd
"""

from upes_twin.cli.script import parser, run_script


def main() -> int:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--joint", choices=["shoulder", "elbow"], default="shoulder")
    p.add_argument("--target", type=int, choices=[140, 260], default=260, help="[N]")
    args = p.parse_args()
    return run_script(f"load4kg_{args.joint}_{args.target}", args)


if __name__ == "__main__":
    raise SystemExit(main())
