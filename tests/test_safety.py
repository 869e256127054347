"""Safety checks of the real backend (DESIGN §6, issue #14 item 4): clipping, step limit, workspace box, watchdog."""

import time

import numpy as np
import pytest

from envs.real.safety import SafetyError, SafetyLimits, Watchdog

LIMITS = SafetyLimits((-0.3, -0.3, 0.0), (0.3, 0.3, 0.4), max_step=0.03, max_rotation_step=0.2)


def test_actions_are_checked_and_clipped():
    np.testing.assert_allclose(LIMITS.check_action([2, -3, 0.5, 0, 0, 0]), [1, -1, 0.5, 0, 0, 0])
    with pytest.raises(SafetyError, match=r"shape \(6,\), got \(5,\)"):
        LIMITS.check_action(np.zeros(5))
    with pytest.raises(SafetyError, match="NaN or inf"):
        LIMITS.check_action([0, 0, float("nan"), 0, 0, 0])


def test_targets_move_at_most_max_step_and_stay_in_the_workspace():
    cur = np.array([0.0, 0.0, 0.2])
    target, changed = LIMITS.limit_target(cur, cur + [0.1, 0.0, 0.0])
    assert changed
    np.testing.assert_allclose(target, [0.03, 0.0, 0.2])
    same, changed = LIMITS.limit_target(cur, cur + [0.01, 0.0, 0.0])
    assert not changed and np.allclose(same, [0.01, 0.0, 0.2])
    edge, changed = LIMITS.limit_target(np.array([0.29, 0.0, 0.01]), np.array([0.31, 0.0, -0.01]))
    assert changed and np.allclose(edge, [0.3, 0.0, 0.0])
    np.testing.assert_allclose(np.linalg.norm(LIMITS.limit_rotation([0.0, 0.0, 1.0])), 0.2)
    with pytest.raises(SafetyError, match="3 finite numbers"):
        LIMITS.limit_target(cur, [0.0, np.inf, 0.0])
    with pytest.raises(ValueError, match="low < high"):
        SafetyLimits((0, 0, 0), (0.1, -0.1, 0.1))


def test_watchdog_fires_once_after_the_commands_stop_and_rearms_on_the_next():
    fired = []
    dog = Watchdog(0.3, lambda: fired.append(time.monotonic()))
    time.sleep(0.4)
    assert fired == []  # not armed before the first command
    for _ in range(10):  # commands every 50 ms: never fires
        dog.kick()
        time.sleep(0.05)
    assert fired == []
    time.sleep(0.5)
    assert len(fired) == 1 and 0.3 <= dog.reaction_s[0] < 0.4
    time.sleep(0.4)
    assert len(fired) == 1  # once per silence
    dog.kick()
    time.sleep(0.45)
    assert len(fired) == 2
    dog.close()
