#!/usr/bin/env python3
"""Discontinuity tests of Sec. 5.2 and Figs. 14-15: 260 N ramp, then 100 N from t = 10 s.

python scenarios/discontinuity.py --joint elbow --with pid --save elbow_pid.rrd
"""

from upes_twin.cli.script import parser, run_script


def main() -> int:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--joint", choices=["shoulder", "elbow"], default="shoulder")
    p.add_argument(
        "--with",
        dest="which",
        choices=["ipsmc_leso", "pid"],
        default="ipsmc_leso",
        help="the paper's controller or its PID baseline (Table 7)",
    )
    args = p.parse_args()
    return run_script(f"jump_{args.joint}_{args.which}", args)


if __name__ == "__main__":
    raise SystemExit(main())
