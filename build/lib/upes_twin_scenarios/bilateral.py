#!/usr/bin/env python3
"""All four joints at once: 260 N ramps on both shoulders and elbows with the 4 kg tube.

python scenarios/bilateral.py --save bilateral.rrd
"""

from upes_twin.cli.script import parser, run_script


def main() -> int:
    return run_script("bilateral_260", parser(__doc__.splitlines()[0]).parse_args())


if __name__ == "__main__":
    raise SystemExit(main())
