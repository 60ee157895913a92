"""The JSON report of a torch benchmark: its results and the machine they ran on."""

import json
import os
import platform

import torch


def write_report(path, report):
    """Write ``report`` and a ``machine`` record (platform, CPUs, torch) to ``path`` as JSON."""
    report = {**report, 'machine': {'platform': platform.platform(), 'cpus': os.cpu_count(),
                                    'torch': torch.__version__}}
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(report, stream, indent=1)
    print(f'wrote {path}')
