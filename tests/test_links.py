"""Both transport links behind one interface: a port that cannot open is a counted bus error with back-off,
never an exception into the loop; each link decodes its own frames into the same sample."""

import numpy as np
import pytest

from imuedge.runtime.health import Health
from imuedge.runtime.imu_decoders import ImuSample
from imuedge.runtime.links.base import Link
from imuedge.runtime.links.can_link import CanLink
from imuedge.runtime.links.mavlink_link import MavlinkLink
from imuedge.runtime.runtime_config import CanSourceConfig, MavlinkSourceConfig


def _links(tmp_path, health):
    missing = str(tmp_path / "no-such-port")
    return [CanLink(CanSourceConfig(interface="slcan", channel=missing, options={"sleep_after_open": 0}), health, 0.01, 0.05, 2.0),
            MavlinkLink(MavlinkSourceConfig(device=missing), health, 0.01, 0.05, 2.0)]


@pytest.mark.parametrize("which", [0, 1], ids=["can", "mavlink"])
def test_a_port_that_cannot_open_is_a_counted_bus_error_and_retried_later(tmp_path, which):
    health = Health()
    link = _links(tmp_path, health)[which]
    assert isinstance(link, Link)
    assert link.recv(0.01) is None and not link.connected
    assert health.counts["bus_error"] == 1
    assert link.recv(0.01) is None and health.counts["bus_error"] == 1  # backing off: not retried at once
    link.send_health(health)  # nothing to send to: no exception either
    link.close()


def test_the_can_link_decodes_an_imu_sample_from_its_two_frames(tmp_path):
    import can

    from imuedge.core.protocol.can_frames import CanCodec

    health = Health()
    link = CanLink(CanSourceConfig(interface="virtual", channel="links-test"), health, 0.01, 0.05, 2.0)
    gyro, accel = CanCodec().encode_imu(3, [0.1, -0.2, 0.3], [0.0, 0.0, 9.81], 0.03)
    assert link.decode(gyro, 0.0) is None
    sample = link.decode(accel, 0.0)
    assert isinstance(sample, ImuSample)
    np.testing.assert_allclose(sample.gyr_rad_s, [0.1, -0.2, 0.3], atol=1e-4)
    assert isinstance(gyro, can.Message)
    link.close()
