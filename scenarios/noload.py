#!/usr/bin/env python3
"""No-load assist tests of Table 4 and Figs. 8-9: a quintic ramp to 140 or 260 N, IPSMC-LESO.

python scenarios/noload.py --joint elbow --target 140 --save elbow_140.rrd
"""

from upes_twin.cli.script import parser, run_script


def main() -> int:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--joint", choices=["shoulder", "elbow"], default="shoulder")
    p.add_argument("--target", type=int, choices=[140, 260], default=260, help="[N]")
    args = p.parse_args()
    return run_script(f"noload_{args.joint}_{args.target}", args)


if __name__ == "__main__":
    raise SystemExit(main())
