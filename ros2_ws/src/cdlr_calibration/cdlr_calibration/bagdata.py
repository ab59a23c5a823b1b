"""A recorded bag as a calibration Recording (and a Recording as a bag, for tests and in-process runs).

    rec = read_bag('calib_bag')     # the encoders, the load cells, the tracker of a session (cdlr_bag.reader)
    robot = recorded_robot('calib_bag')   # the robot file the session ran on, or None (an older bag)
    write_bag('calib_bag', rec)     # the same three topics, as the driver publishes them

The topics are cdlr_common.topics' ENCODERS (JointState: position = drum angles), TENSIONS
(JointState: effort = load-cell readings) and OPTICAL_POSITION (PointStamped), read with the
project's CDR codec (cdlr_common.fastcdr). Time = the header stamps (the measurement times).
A bag that cannot calibrate raises CalibrationError naming what is missing.

The robot: a session recorded by the launcher carries in its custom_data (metadata.yaml and the
MCAP's rosbag2 metadata record) the robot file its controller ran on, written by
cdlr_bringup.session.robot_identity under the ROBOT_KEYS below; pipeline.check_robot compares it
with the nominal file given to calibrate.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np
import yaml

from cdlr_bag.reader import BagError, BagReader
from cdlr_common import fastcdr, topics

from .estimator import CalibrationError
from .holds import Recording

STREAMS = {topics.ENCODERS: 'the encoders', topics.TENSIONS: 'the load cells (tensions)',
           topics.OPTICAL_POSITION: 'the optical tracker'}
TYPES = {topics.ENCODERS: 'sensor_msgs/msg/JointState', topics.TENSIONS: 'sensor_msgs/msg/JointState',
         topics.OPTICAL_POSITION: 'geometry_msgs/msg/PointStamped'}


def _stamp(h) -> float:
    return h.stamp.sec + h.stamp.nanosec * 1e-9


def _ordered(names, values, expected) -> list:
    """Values in the order of `expected` names (the message may list them in any order)."""
    if list(names) == list(expected) or not names:
        return list(values)
    index = {n: i for i, n in enumerate(names)}
    return [values[index[n]] for n in expected]


# custom_data keys of the robot identity (cdlr_bringup.session.robot_identity writes them)
ROBOT_KEYS = {'node': 'robot.node', 'file': 'robot.file', 'overrides': 'robot.overrides',
              'fingerprint': 'robot.fingerprint', 'config': 'robot.config'}


@dataclass(frozen=True)
class RecordedRobot:
    """The robot a bag's session ran on: the node whose robot file it is, the file (absolute), its
    robot_overrides ('' = none), its fingerprint (cdlr_model.config) and its YAML form (None when the
    bag holds none or it is not readable JSON)."""
    node: str
    file: str
    overrides: str
    fingerprint: str
    config: dict | None


def _open(path: str) -> BagReader:
    if not os.path.exists(path):
        raise CalibrationError(f'bag not found: {path}')
    try:
        reader = BagReader(path)
    except BagError as exc:
        raise CalibrationError(f'cannot read bag {path}: {exc}') from None
    if reader.message_count == 0:
        raise CalibrationError(f'bag {path} is empty (no messages): record a calibration session '
                               f'(cdlr_calibration/config/calibration.yaml)')
    return reader


def _custom_data(reader: BagReader) -> dict:
    """The bag's custom_data: metadata.yaml's, else (a single .mcap) the last rosbag2 metadata record's."""
    if reader.metadata is not None:
        custom = reader.metadata.get('custom_data')
        return dict(custom) if isinstance(custom, dict) else {}
    from mcap.reader import SeekingReader
    custom = {}
    for bf in reader.files:
        try:
            with open(bf.path, 'rb') as f:
                for record in SeekingReader(f).iter_metadata():
                    if record.name == 'rosbag2' and record.metadata.get('serialized_metadata'):
                        meta = yaml.safe_load(record.metadata['serialized_metadata']) or {}
                        info = meta.get('rosbag2_bagfile_information', meta) if isinstance(meta, dict) else {}
                        if isinstance(info, dict) and isinstance(info.get('custom_data'), dict):
                            custom = dict(info['custom_data'])
        except Exception:  # noqa: BLE001 - an unreadable metadata record: the bag says nothing
            continue
    return custom


def recorded_robot(path: str) -> RecordedRobot | None:
    """The robot the bag's session ran on, or None when the bag does not say (recorded before the
    launcher wrote it, or by another recorder). Raises CalibrationError like read_bag for a bag that
    is missing, unreadable or empty."""
    custom = _custom_data(_open(path))
    values = {k: str(custom.get(key) or '') for k, key in ROBOT_KEYS.items()}
    if not values['fingerprint']:
        return None
    try:
        config = json.loads(values['config']) if values['config'] else None
    except ValueError:
        config = None
    return RecordedRobot(values['node'], values['file'], values['overrides'], values['fingerprint'],
                         config if isinstance(config, dict) else None)


def read_bag(path: str) -> Recording:
    reader = _open(path)
    counts = {t: (reader.topics[t].message_count if t in reader.topics else 0) for t in STREAMS}
    missing = [f'{t} ({what})' for t, what in STREAMS.items() if counts[t] == 0]
    if missing:
        raise CalibrationError(f'bag {path} has no messages on {", ".join(missing)}: cannot calibrate without them')
    data = {t: ([], []) for t in STREAMS}
    try:
        for m in reader.messages(topics=list(STREAMS)):
            _decode(m.topic, m.data, data)
    except (BagError, fastcdr.FastCodecError, KeyError, IndexError) as exc:
        raise CalibrationError(f'bag {path}: a message could not be read ({exc})') from None
    (te, th), (tt, tn), (tp, pp) = (data[t] for t in STREAMS)
    return Recording(np.array(te), np.array(th).reshape(-1, 4), np.array(tt), np.array(tn).reshape(-1, 4),
                     np.array(tp), np.array(pp).reshape(-1, 3))


def _decode(topic: str, raw, data: dict) -> None:
    times, values = data[topic]
    if topic == topics.OPTICAL_POSITION:
        m = fastcdr.decode_point_stamped(raw)
        times.append(_stamp(m.header))
        values.append((m.point.x, m.point.y, m.point.z))
        return
    m = fastcdr.decode_joint_state(raw)
    if topic == topics.ENCODERS:
        v = _ordered(m.name, m.position, topics.MOTOR_NAMES)
    else:
        v = _ordered(m.name, m.effort, topics.CABLE_NAMES)
    if len(v) == 4:
        times.append(_stamp(m.header))
        values.append(v)


def write_bag(path: str, rec: Recording, streams=tuple(STREAMS), custom_data: dict | None = None) -> None:
    """The recording as an MCAP bag of the given streams (log time = stamp) and custom_data."""
    from cdlr_bag.writer import BagWriter
    w = BagWriter(path, custom_data=custom_data)
    for t in streams:
        w.create_topic(t, TYPES[t])
    rows = []
    if topics.ENCODERS in streams:
        rows += [(t, topics.ENCODERS, v) for t, v in zip(rec.encoder_time, rec.theta)]
    if topics.TENSIONS in streams:
        rows += [(t, topics.TENSIONS, v) for t, v in zip(rec.tension_time, rec.tension)]
    if topics.OPTICAL_POSITION in streams:
        rows += [(t, topics.OPTICAL_POSITION, v) for t, v in zip(rec.tracker_time, rec.tracker)]
    rows.sort(key=lambda r: r[0])
    for t, topic, v in rows:
        ns = int(round(float(t) * 1e9))
        if topic == topics.OPTICAL_POSITION:
            data = fastcdr.encode_point_stamped(ns, topics.BASE_FRAME, *map(float, v))
        elif topic == topics.ENCODERS:
            data = fastcdr.encode_joint_state(ns, topics.MOTOR_NAMES, position=[float(x) for x in v])
        else:
            data = fastcdr.encode_joint_state(ns, topics.CABLE_NAMES, effort=[float(x) for x in v])
        w.write(topic, data, ns)
    w.close()
