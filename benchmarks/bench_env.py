"""Env steps per second of the batched trainer env for K three-vessel formations.

One env step is one formation advanced by one sample (observations, rewards and auto-reset
included), so a batched call over K copies counts K env steps. Usage::

    python benchmarks/bench_env.py [output/bench_env.json] [--seconds 2.0]
"""

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Runs from a bare checkout too, without the workspace installed.
sys.path.insert(0, os.path.join(_ROOT, 'ros_ws', 'src', 'usv_formation'))

from usv_formation.batch_env import BatchFormationEnv  # noqa: E402, I100
from usv_formation.formation import load_formation  # noqa: E402
from usv_formation.kinematics import VesselLimits  # noqa: E402

SIZES = (1, 64, 1024)


def measure(env, seconds, rng):
    """Run random actions for about ``seconds`` and return env steps per second."""
    env.reset(seed=0)
    shape = (env.num_envs, len(env.formation.vessels))
    accel = rng.uniform(-1.0, 1.0, size=(64,) + shape)
    turn = rng.uniform(-0.1, 0.1, size=(64,) + shape)
    calls = 0
    start = time.perf_counter()
    while True:
        env.step(accel[calls % 64], turn[calls % 64])
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds and calls >= 10:
            return calls * env.num_envs / elapsed, calls


def main(argv=None):
    """Measure every size, print a table and write the JSON report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('output', nargs='?', default=os.path.join('output', 'bench_env.json'))
    parser.add_argument('--seconds', type=float, default=2.0, help='time per size (s)')
    args = parser.parse_args(argv)
    formation = load_formation(os.path.join(_ROOT, 'params', 'formations', 'training.yaml'))
    limits = VesselLimits.from_yaml(os.path.join(_ROOT, 'params', 'vessels.yaml'))
    rng = np.random.default_rng(0)
    results = []
    for size in SIZES:
        env = BatchFormationEnv(formation, limits, size, seed=0)
        rate, calls = measure(env, args.seconds, rng)
        results.append({'num_envs': size, 'env_steps_per_s': rate,
                        'batched_calls_per_s': rate / size, 'calls': calls})
    report = {
        'formation': formation.name,
        'vessels': len(formation.vessels),
        'machine': {'processor': platform.processor() or platform.machine(),
                    'cpus': os.cpu_count(), 'python': platform.python_version(),
                    'numpy': np.__version__},
        'results': results,
    }
    directory = os.path.dirname(args.output)
    if directory:
        os.makedirs(directory, exist_ok=True)
    with open(args.output, 'w', encoding='utf-8') as stream:
        json.dump(report, stream, indent=2)
    print(f'{"K":>6} {"env steps/s":>14} {"calls/s":>10}')
    for row in results:
        print(f'{row["num_envs"]:>6} {row["env_steps_per_s"]:>14,.0f} '
              f'{row["batched_calls_per_s"]:>10,.0f}')
    print(f'written to {args.output}')


if __name__ == '__main__':
    main()
