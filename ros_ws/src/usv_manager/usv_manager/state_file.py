"""The formation manager's state file: what a restarted manager needs to carry on.

One YAML mapping: ``formation`` (the roster as a formation file the core reads back, or null
while the formation is empty), ``revision``, ``step`` (the simulator's newest sample when it
was written), ``goal`` ([x, y] or null), ``used_ids`` and ``gone`` (id of every lost or left
vessel -> the vessel it followed, '' for a leader). It is written to a temporary file in the
same directory and renamed over the old one (``os.replace``), so a manager killed mid-write
leaves the previous complete file.
"""

from dataclasses import dataclass
import os

from usv_formation.formation import FormationError
from usv_formation.formation import parse_formation
import yaml


@dataclass
class ManagerState:
    """The persistent part of the manager's state."""

    formation: object
    revision: int
    step: int
    goal: tuple
    used_ids: set
    gone: dict


def save(path, state):
    """Write ``state`` (a :class:`ManagerState`) to ``path`` atomically; OSError on failure."""
    mapping = {
        'formation': state.formation.to_mapping() if state.formation is not None else None,
        'revision': int(state.revision), 'step': int(state.step),
        'goal': [float(v) for v in state.goal] if state.goal is not None else None,
        'used_ids': sorted(state.used_ids), 'gone': dict(sorted(state.gone.items()))}
    temporary = f'{path}.tmp'
    with open(temporary, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(mapping, stream, sort_keys=False)
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(temporary, path)


def load(path):
    """Read a state file; ValueError (naming the file and the field) or OSError if unusable."""
    with open(path, encoding='utf-8') as stream:
        try:
            mapping = yaml.safe_load(stream)
        except (yaml.YAMLError, UnicodeDecodeError) as error:
            raise ValueError(f'{path}: not a YAML state file: {error}') from None
    if not isinstance(mapping, dict):
        raise ValueError(f'{path}: expected a mapping')
    try:
        formation = (parse_formation(mapping['formation'], f'{path} (formation)')
                     if mapping.get('formation') is not None else None)
        goal = mapping.get('goal')
        state = ManagerState(
            formation=formation, revision=int(mapping['revision']), step=int(mapping['step']),
            goal=(float(goal[0]), float(goal[1])) if goal is not None else None,
            used_ids=set(map(str, mapping['used_ids'])),
            gone={str(k): str(v) for k, v in mapping['gone'].items()})
    except KeyError as error:
        raise ValueError(f'{path}: field {error.args[0]!r}: missing') from None
    except (TypeError, AttributeError, IndexError) as error:
        raise ValueError(f'{path}: malformed field: {error}') from None
    except FormationError as error:
        raise ValueError(str(error)) from None
    return state


def other_run(saved, step, simulated):
    """Why the simulator at ``step`` with vessels ``simulated`` runs another run, else None.

    The same run has reached at least the saved step and still lists every saved member.
    """
    if step < saved.step:
        return f'the simulator is at step {step}, before the saved step {saved.step}: a new run'
    members = saved.formation.ids if saved.formation is not None else []
    absent = [vid for vid in members if vid not in simulated]
    if absent:
        return f"saved members {absent} are not among the simulator's vessels"
    return None
