"""``record``: record ROS 2 topics into a rosbag2 (MCAP) bag, like ``ros2 bag record -s mcap``.

Examples::

    record -a -o run1                          # everything, discovered continuously
    record /cdlr/encoders /cdlr/tensions       # named topics
    record -e '^/cdlr/' -x '/debug$'           # regex, exclusions
    record -a --compression zstd -b 100000000  # zstd chunks, split at ~100 MB
    record -a -d 60 --stop-after 600           # 60 s files, stop after 10 min

SIGINT (Ctrl-C) or SIGTERM: the bag is closed (summary, index, metadata.yaml)
and the exit code is 0.
"""
from __future__ import annotations

import argparse
import re
import sys
import threading
import time
from datetime import datetime

from .signals import StopFlag, stop_on_signals
from .writer import DEFAULT_CHUNK_SIZE, PRESETS, BagWriteError, BagWriter


def split_ros_args(argv):
    """(our arguments, ['--ros-args', ...] sections) of a command line."""
    ours, ros, in_ros = [], [], False
    for a in argv:
        if a == '--ros-args':
            in_ros = True
            ros.append(a)
        elif in_ros and a == '--':
            in_ros = False
        elif in_ros:
            ros.append(a)
        else:
            ours.append(a)
    return ours, ros


PROG = 'record'


def _parse_custom(items):
    out = {}
    for item in items or []:
        if '=' not in item:
            raise ValueError(f'--custom-data expects KEY=VALUE, got {item!r}')
        k, v = item.split('=', 1)
        out[k] = v
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description='Record ROS 2 topics into a rosbag2 bag with MCAP storage '
        '(what `ros2 bag record -s mcap` writes on Jazzy).',
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split('\n', 2)[2])
    sel = p.add_argument_group('topic selection')
    sel.add_argument('topics', nargs='*', metavar='TOPIC', help='topic names to record')
    sel.add_argument('-a', '--all', '--all-topics', dest='all_topics', action='store_true',
                     help='record all (published, non-hidden) topics')
    sel.add_argument('-e', '--regex', action='append', default=[], metavar='REGEX',
                     help='record topics whose name matches (re.search); repeatable')
    sel.add_argument('-x', '--exclude-regex', action='append', default=[], metavar='REGEX',
                     help='do not record topics matching; repeatable')
    sel.add_argument('--exclude-topics', nargs='+', default=[], metavar='TOPIC',
                     help='do not record these topics')
    sel.add_argument('--include-hidden-topics', action='store_true',
                     help='also record hidden topics (a name token starting with _)')
    sel.add_argument('--include-unpublished-topics', action='store_true',
                     help='also subscribe to topics that have no publisher yet')
    sel.add_argument('-p', '--polling-interval', type=float, default=100.0, metavar='MS',
                     help='graph polling interval for new topics, ms (default 100)')
    sel.add_argument('--no-discovery', action='store_true',
                     help='only record topics found at start-up (first poll)')
    out = p.add_argument_group('output')
    out.add_argument('-o', '--output', metavar='DIR',
                     help='bag directory to create (default rosbag2_YYYY_MM_DD-HH_MM_SS)')
    out.add_argument('-s', '--storage', default='mcap', choices=['mcap'],
                     help='storage plugin (only mcap)')
    out.add_argument('--storage-preset-profile', choices=sorted(PRESETS), default='none',
                     help="rosbag2_storage_mcap preset (none, fastwrite, zstd_fast, zstd_small)")
    out.add_argument('--compression', '--chunk-compression', dest='compression',
                     choices=['none', 'zstd', 'lz4'], default=None,
                     help='chunk compression (default: from the preset, none)')
    out.add_argument('--chunk-size', type=int, default=None, metavar='BYTES',
                     help=f'chunk size before compression (default {DEFAULT_CHUNK_SIZE})')
    out.add_argument('--no-crc', action='store_true',
                     help="write no chunk CRCs (rosbag2's default; CRCs detect corruption)")
    out.add_argument('-b', '--max-bag-size', type=int, default=0, metavar='BYTES',
                     help='split the bag into files of about this size (0: no split)')
    out.add_argument('-d', '--max-bag-duration', type=float, default=0.0, metavar='SECONDS',
                     help='split the bag into files of this duration (0: no split)')
    out.add_argument('--flush-interval', type=float, default=1.0, metavar='SECONDS',
                     help='close the open chunk at least this often, so a crash loses at '
                          'most this much (default 1; 0: only when chunks are full)')
    out.add_argument('--custom-data', nargs='+', default=[], metavar='KEY=VALUE',
                     help='custom_data stored in the bag metadata')
    run = p.add_argument_group('run')
    run.add_argument('--qos-depth', type=int, default=10000, metavar='N',
                     help='history depth of the recording subscriptions (default 10000: '
                          'a 10 kHz topic survives a 1 s stall without loss)')
    run.add_argument('--stop-after', type=float, default=0.0, metavar='SECONDS',
                     help='stop recording after this many seconds (0: until SIGINT/SIGTERM)')
    run.add_argument('--node-name', default='cdlr_bag_recorder', help='recorder node name')
    run.add_argument('-q', '--quiet', action='store_true', help='log warnings and errors only')
    return p


def _error(text: str, code: int = 2) -> int:
    print(f'{PROG}: error: {text}', file=sys.stderr, flush=True)
    return code


def _check_arguments(args) -> tuple[dict, str | None]:
    """(custom data, None) when the arguments are usable, else ({}, the first problem found)."""
    if not (args.topics or args.all_topics or args.regex or args.include_hidden_topics):
        return {}, 'no topics selected: give topic names, -a/--all or -e/--regex'
    for r in args.regex + args.exclude_regex:
        try:
            re.compile(r)
        except re.error as exc:
            return {}, f'invalid regular expression {r!r}: {exc}'
    try:
        custom = _parse_custom(args.custom_data)
    except ValueError as exc:
        return {}, str(exc)
    if args.polling_interval <= 0:
        return {}, '--polling-interval must be > 0'
    return custom, None


def _logger(quiet: bool):
    """log(text) to stderr, one line at a time from any thread; with quiet only warnings and errors."""
    lock = threading.Lock()

    def log(text: str) -> None:
        if quiet and 'WARNING' not in text and 'ERROR' not in text:
            return
        with lock:
            print(text, file=sys.stderr, flush=True)
    return log


def _open_writer(args, output: str, custom: dict) -> BagWriter:
    return BagWriter(output, storage_preset_profile=args.storage_preset_profile,
                     compression=args.compression, chunk_size=args.chunk_size,
                     crc=False if args.no_crc else None,
                     max_bagfile_size=args.max_bag_size,
                     max_bagfile_duration=args.max_bag_duration, custom_data=custom)


def selection(argv) -> tuple:
    """(TopicFilter, recorder node name) of a `record` command line: which topics that recorder takes."""
    from .recorder import TopicFilter
    args = build_parser().parse_args(list(argv))
    return TopicFilter(_recorder_options(args)), args.node_name


def _recorder_options(args):
    from .recorder import RecorderOptions
    return RecorderOptions(
        topics=args.topics, regex=args.regex, all_topics=args.all_topics,
        exclude_topics=args.exclude_topics, exclude_regex=args.exclude_regex,
        include_hidden_topics=args.include_hidden_topics,
        include_unpublished_topics=args.include_unpublished_topics,
        polling_interval=args.polling_interval / 1000.0, discovery=not args.no_discovery,
        qos_depth=args.qos_depth, flush_interval=args.flush_interval)


def _start_message(writer: BagWriter, args) -> str:
    return (f'[record] Recording to {writer.uri} (chunk compression {writer.compression}, '
            f'chunk size {writer.chunk_size} B'
            + (f', split at {args.max_bag_size} B' if args.max_bag_size else '')
            + (f', split every {args.max_bag_duration} s' if args.max_bag_duration else '')
            + ')')


def _poll_until_stopped(recorder, options, stop_after: float, stop: StopFlag, log) -> float:
    """Poll the graph for new topics until a signal, a writer failure or --stop-after; the seconds recorded.

    Without discovery the graph is still polled for the first second (topics found at start-up).
    """
    t0 = time.monotonic()
    first_round_until = t0 + 1.0
    while not stop.is_set():
        if stop.wait(options.polling_interval):
            break
        if recorder.failed.is_set():
            break
        if options.discovery or time.monotonic() < first_round_until:
            recorder.poll()
        if stop_after and time.monotonic() - t0 >= stop_after:
            log(f'[record] --stop-after {stop_after:g} s reached')
            break
    return time.monotonic() - t0


def _record(args, ros_args: list[str], writer: BagWriter, stop: StopFlag, log):
    """Record into `writer` until stopped; (recorder, seconds recorded). The bag is closed and rclpy shut down."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .recorder import Recorder
    rclpy.init(args=['record'] + ros_args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    recorder = None
    closed = False
    try:
        node = rclpy.create_node(args.node_name, start_parameter_services=False)
        options = _recorder_options(args)
        recorder = Recorder(node, writer, options, log=log)
        log(_start_message(writer, args))
        recorder.start()
        elapsed = _poll_until_stopped(recorder, options, args.stop_after, stop, log)
        recorder.stop()
        closed = True
    finally:
        if recorder is None:
            try:
                writer.close()
            except BagWriteError:
                pass
        _bounded_teardown(node, rclpy, 0 if closed else 1)
    return recorder, elapsed


TEARDOWN_HANG = 5.0     # wall s rclpy's teardown may take once the bag is closed


def _bounded_teardown(node, rclpy, code: int) -> None:
    """destroy_node and rclpy.shutdown, at most TEARDOWN_HANG s: then every thread's stack, and the process
    ends with SIGALRM if the bag is closed (code 0: the launcher reads it as a clean exit), else with exit
    code 1. GIL-free, as cdlr_common.node.bound_teardown (not imported: cdlr_bag depends on no other
    package of the project): rclpy's teardown once hung holding the GIL, and a Python timer never fired."""
    import faulthandler
    import signal

    sys.stderr.flush()
    faulthandler.dump_traceback_later(TEARDOWN_HANG, exit=code != 0, file=sys.stderr)
    if code == 0:
        signal.setitimer(signal.ITIMER_REAL, TEARDOWN_HANG + 0.5)
    try:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        faulthandler.cancel_dump_traceback_later()


def _log_summary(writer: BagWriter, recorder, elapsed: float, log) -> None:
    n = writer.message_count
    log(f'[record] Closed {writer.uri}: {n} messages, {len(writer.topics)} topics, '
        f'{len(writer.files)} file(s), {writer.bytes_written / 1e6:.2f} MB of messages in '
        f'{elapsed:.1f} s (max writer backlog {recorder.max_backlog} messages)')
    for name, topic in sorted(writer.topics.items()):
        log(f'[record]   {name}: {topic.message_count}')


def main(argv=None) -> int:
    args_in = sys.argv[1:] if argv is None else list(argv)
    ros_free, ros_args = split_ros_args(args_in)
    args = build_parser().parse_args(ros_free)
    custom, problem = _check_arguments(args)
    if problem is not None:
        return _error(problem)
    output = args.output or datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
    log = _logger(args.quiet)
    try:
        writer = _open_writer(args, output, custom)
    except BagWriteError as exc:
        return _error(str(exc))
    stop = StopFlag()           # lock-free: set from the signal handler (cdlr_bag.signals)
    stop_on_signals(stop, '[record] still closing the bag, please wait (kill -9 leaves a truncated '
                          'file that bag_recover can repair)')
    recorder, elapsed = _record(args, ros_args, writer, stop, log)
    if recorder.error:
        return _error(f'recording failed: {recorder.error} (bag: {writer.uri})', 1)
    _log_summary(writer, recorder, elapsed, log)
    return 0

if __name__ == '__main__':
    sys.exit(main())
