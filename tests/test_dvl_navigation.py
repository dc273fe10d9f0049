"""The vehicle's DVL navigator (runtime, per sample) and the offline dead reckoning ``imuedge eval`` scores with
(core, whole arrays) are one computation: fed the same attitude and DVL reports, they give the same positions."""

import numpy as np

from imuedge.core.dvl_dead_reckoning import dvl_dead_reckoning_m
from imuedge.core.rotations import integrate_rates
from imuedge.runtime.navigators import DvlNavigator


def test_the_runtime_dvl_navigator_equals_the_offline_dead_reckoning():
    rng = np.random.default_rng(5)
    n, period_s = 3000, 0.01
    t_s = np.arange(n) * period_s
    quat = integrate_rates(np.array([1.0, 0, 0, 0]), rng.normal(0, 0.3, (n, 3)), period_s)
    dvl_vel = rng.normal(0, 1.5, (n, 3))
    reports = np.zeros(n, bool)
    reports[150::20] = True  # 5 Hz from 1.5 s on
    valid = reports & (rng.random(n) > 0.2)  # some reports without bottom lock
    p0 = np.array([10.0, -4.0, 2.0])

    offline = dvl_dead_reckoning_m(t_s, quat, np.where(valid[:, None], dvl_vel, np.nan), valid, p0)

    navigator = DvlNavigator(p0)
    online = np.full((n, 3), np.nan)
    for k in range(n):
        if reports[k]:  # the DVL frame arrives before sample k's IMU frames
            navigator.on_dvl(dvl_vel[k], bool(valid[k]))
        online[k] = p0 if navigator.position_m is None else navigator.position_m  # this sample's position
        navigator.advance(quat[k].tolist(), period_s)

    first = int(np.argmax(valid))
    assert navigator.position_m is not None and first > 0
    np.testing.assert_allclose(online, offline, rtol=0, atol=1e-9)
