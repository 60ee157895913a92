"""The fuzz properties of tests/fuzz with many generated cases; writes output/fuzz.json.

Runs pytest on tests/fuzz with the hypothesis profile ``bench`` (random examples, the example
database under output/hypothesis) and ``--examples`` examples per property, then writes per
property the cases hypothesis ran (all phases), how many passed and failed, whether the test
passed and its wall time, and the totals. Usage (with the workspace sourced)::

    python benchmarks/fuzz.py [--examples 1100] [--out output/fuzz.json] [-k EXPR]
"""

import argparse
import json
import os
from pathlib import Path
import platform
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parent.parent


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--examples', type=int, default=1100,
                        help='examples per property (default 1100: about 11900 cases in all)')
    parser.add_argument('--out', default=str(ROOT / 'output' / 'fuzz.json'))
    parser.add_argument('-k', default=None, help='pytest -k expression (a subset)')
    args = parser.parse_args()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    cases_file = out.with_suffix('.cases.jsonl')
    cases_file.unlink(missing_ok=True)
    env = dict(os.environ, USV_FUZZ_PROFILE='bench', USV_FUZZ_EXAMPLES=str(args.examples),
               USV_FUZZ_REPORT=str(cases_file))
    command = [sys.executable, '-m', 'pytest', 'tests/fuzz', '-q', '-p', 'no:cacheprovider',
               '-o', 'timeout=3600'] + (['-k', args.k] if args.k else [])
    started = time.monotonic()
    result = subprocess.run(command, cwd=ROOT, env=env, check=False)
    wall = time.monotonic() - started
    properties = []
    if cases_file.exists():
        properties = [json.loads(line) for line in cases_file.read_text().splitlines()]
    report = {
        'examples_per_property': args.examples,
        'properties': properties,
        'cases': sum(p['cases'] for p in properties),
        'failing_cases': sum(p['failing'] for p in properties),
        'failed_properties': [p['test'] for p in properties if not p['passed']],
        'pytest_exit_code': result.returncode,
        'wall_s': round(wall, 1),
        'host': {'machine': platform.machine(), 'cpus': os.cpu_count(),
                 'load_average': os.getloadavg()},
    }
    out.write_text(json.dumps(report, indent=2) + '\n')
    print(f'{report["cases"]} cases in {len(properties)} properties, '
          f'{report["failing_cases"]} failing, {wall:.0f} s; wrote {out}')
    return result.returncode


if __name__ == '__main__':
    sys.exit(main())
