"""SetpointGate: what bridge_node's setpoint timer sends (RC override, attitude targets) and
which mode it asks the autopilot for when the targets stop and come again; no ROS, no
MAVLink: request_mode is a recorder."""
from quad_mavlink_bridge.setpoints import SetpointGate


class Modes:
    def __init__(self, ok=True):
        self.asked, self.ok = [], ok

    def __call__(self, mode):
        self.asked.append(mode)
        return self.ok


def fed(gate, now):
    gate.set_attitude_target('q', now)
    gate.set_thrust(1.4, now)


def test_targets_are_sent_while_fresh_with_the_thrust_clamped():
    g, modes = SetpointGate(0.3, 'guided_nogps', 'land'), Modes()
    assert g.tick(0.0, True, modes).target is None           # nothing received yet
    fed(g, 0.0)
    assert g.tick(0.1, True, modes).target == ('q', 1.0)
    g.set_thrust(-0.2, 0.2)
    assert g.tick(0.3, True, modes).target == ('q', 0.0)
    assert modes.asked == []


def test_stopped_targets_ask_for_the_fallback_once_and_the_mode_again_when_they_resume():
    g, modes = SetpointGate(0.3, 'guided_nogps', 'land'), Modes()
    fed(g, 0.0)
    g.tick(0.1, True, modes)
    t = g.tick(0.5, True, modes)                 # 0.5 s old: stale
    assert t.target is None and modes.asked == ['LAND'] and g.fell_back
    assert [e.text for e in t.events] == ['attitude targets stopped: autopilot to LAND']
    assert g.tick(0.6, True, modes).events == [] and modes.asked == ['LAND']     # once
    fed(g, 1.0)
    t = g.tick(1.05, True, modes)
    assert t.target == ('q', 1.0) and modes.asked == ['LAND', 'GUIDED_NOGPS']
    assert not g.fell_back and t.events[0].level == 'info'


def test_no_fallback_request_without_a_link_or_a_fallback_mode():
    g, modes = SetpointGate(0.3, 'guided_nogps', 'land'), Modes()
    fed(g, 0.0)
    g.tick(0.1, True, modes)
    assert g.tick(0.2, False, modes).target is None       # link lost: nothing sent, no mode
    assert modes.asked == [] and not g.fell_back
    fed(g, 0.3)
    assert g.tick(0.35, True, modes).target and modes.asked == []   # not fallen back: no mode
    g2, m2 = SetpointGate(0.3, 'guided_nogps', ''), Modes()
    fed(g2, 0.0)
    g2.tick(0.1, True, m2)
    assert g2.tick(1.0, True, m2).events == [] and m2.asked == []


def test_a_refused_fallback_is_not_undone():
    g, modes = SetpointGate(0.3, 'guided_nogps', 'land'), Modes(ok=False)
    fed(g, 0.0)
    g.tick(0.1, True, modes)
    g.tick(0.5, True, modes)
    fed(g, 1.0)
    g.tick(1.05, True, modes)
    assert modes.asked == ['LAND'] and not g.fell_back


def test_rc_override_is_sent_while_fresh_and_released_once():
    g, modes = SetpointGate(0.3, 'guided_nogps'), Modes()
    assert g.tick(0.0, True, modes).rc_release is None       # never active: nothing to release
    g.set_rc_override('rc', 0.0)
    assert g.tick(0.1, True, modes).rc_override == 'rc'
    t = g.tick(0.5, True, modes)
    assert t.rc_override is None and t.rc_release == 'stale source'
    assert g.tick(0.6, True, modes).rc_release is None       # once
    g.set_rc_override('rc', 0.7)
    g.tick(0.8, True, modes)
    assert g.release('link lost') == 'link lost' and g.release('link lost') is None
    assert g.tick(0.9, True, modes, rc_enabled=False).rc_override is None
