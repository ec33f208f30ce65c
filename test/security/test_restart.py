"""A restarted master (a new boot id, sequence numbers from 1 again) is followed at once: whole
flight on the batch engine, the master's signer replaced mid-flight."""
from __future__ import annotations

from followme_msgs_py.auth import Signer
from followme_sim.batch import BatchEngine
from followme_sim.mission import Mission


def test_master_restart_mid_flight_does_not_lock_the_slaves_out(tmp_path, monkeypatch):
    m = Mission(uavs=5, formation="matrix", duration_s=60.0, loss="unrestricted", seed=11)
    clean = BatchEngine(m, tmp_path / "clean.mcap").run()
    engine = BatchEngine(m, tmp_path / "restart.mcap")
    original = BatchEngine._do
    restarted = {}

    def _do(self, uav, actions, now):
        if uav == 0 and now >= 40.0 and not restarted:
            signer = Signer(self.key)  # the master process starts again: a new boot id...
            self._encoders[0] = signer.encode
            self.master._seq = 0       # ...and its sequence numbers start from 1
            restarted["epoch"] = signer.epoch
        return original(self, uav, actions, now)

    monkeypatch.setattr(BatchEngine, "_do", _do)
    r = engine.run()
    assert restarted and r.ok and not r.collisions
    for uid, c in r.counters.items():
        assert c["restarts"] == 1, (uid, c)
        assert c["duplicate"] == 0 and c["old_epoch"] == 0 and c["replayed"] == 0, (uid, c)
        assert c["coordinates_received"] == clean.counters[uid]["coordinates_received"], (uid, c)
    assert all(s == "landed" for uid, s in r.final_states.items() if uid)
    assert abs(r.errors.epsilon_overall.mean - clean.errors.epsilon_overall.mean) < 0.05
