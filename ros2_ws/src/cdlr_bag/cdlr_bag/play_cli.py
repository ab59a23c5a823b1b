"""``play``: publish a rosbag2 (MCAP) bag with its original timing, like ``ros2 bag play``.

Examples::

    play run1                               # bag directory (metadata.yaml + .mcap)
    play run1/run1_0.mcap                   # or a single .mcap file
    play run1 -r 2 --start-offset 5 --duration 10
    play run1 --topics /cdlr/encoders --remap /cdlr/encoders:=/replay/encoders
    play run1 --clock 100 --loop            # /clock at 100 Hz for use_sim_time nodes
    play run1 --info                        # what is in the bag, then exit
    play crashed_bag --recover              # play what a truncated bag still holds

Exit codes: 0 played (or interrupted by SIGINT/SIGTERM), 1 the bag cannot be
read (the message names the file and the problem), 2 bad arguments.
"""
from __future__ import annotations

import argparse
import re
import sys

from .reader import BagError, BagReader
from .record_cli import split_ros_args
from .signals import StopFlag, stop_on_signals

PROG = 'play'


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description='Play a rosbag2 bag (MCAP storage): publishes its messages '
        'with the original timing and the recorded QoS.',
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split('\n', 2)[2])
    p.add_argument('bag', help='bag directory (with metadata.yaml) or .mcap file')
    p.add_argument('-r', '--rate', type=float, default=1.0, help='rate factor (default 1.0)')
    p.add_argument('--start-offset', type=float, default=0.0, metavar='SECONDS',
                   help='start this many seconds after the bag start')
    p.add_argument('--duration', '--playback-duration', dest='duration', type=float,
                   default=None, metavar='SECONDS', help='play only this much bag time')
    p.add_argument('-l', '--loop', action='store_true', help='play again and again')
    p.add_argument('--topics', nargs='+', default=[], metavar='TOPIC',
                   help='play only these topics')
    p.add_argument('-e', '--regex', action='append', default=[], metavar='REGEX',
                   help='play only topics matching (re.search); repeatable')
    p.add_argument('--exclude-topics', nargs='+', default=[], metavar='TOPIC')
    p.add_argument('-x', '--exclude-regex', action='append', default=[], metavar='REGEX')
    p.add_argument('-m', '--remap', nargs='+', action='extend', default=[], metavar='OLD:=NEW',
                   help='publish topic OLD as NEW')
    p.add_argument('--clock', nargs='?', type=float, const=40.0, default=None, metavar='HZ',
                   help='publish /clock at HZ (default 40 when given without a value)')
    p.add_argument('--qos-depth', type=int, default=10, metavar='N',
                   help='history depth of the publishers (rosbag2: 10)')
    p.add_argument('-d', '--delay', type=float, default=0.0, metavar='SECONDS',
                   help='wait this long after creating the publishers (discovery)')
    p.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='SECONDS',
                   help='before playing, wait (at most SECONDS) until every played topic has '
                        'a subscriber')
    p.add_argument('--wait-for-all-acked', type=float, default=1.0, metavar='SECONDS',
                   help='at the end wait up to this long for reliable subscribers to '
                        'acknowledge (0: do not wait)')
    p.add_argument('--recover', action='store_true',
                   help='play what a damaged/truncated bag still holds, saying what was '
                        'readable (instead of refusing it)')
    p.add_argument('--info', action='store_true', help='print what is in the bag and exit')
    p.add_argument('--node-name', default='cdlr_bag_player')
    p.add_argument('-q', '--quiet', action='store_true', help='log warnings and errors only')
    return p


def _error(text: str, code: int) -> int:
    print(f'{PROG}: error: {text}', file=sys.stderr, flush=True)
    return code


def _check_arguments(args) -> tuple[dict, str | None]:
    """(topic remapping, None) when the arguments are usable, else ({}, the first problem found)."""
    if args.rate <= 0:
        return {}, '--rate must be > 0'
    if args.start_offset < 0 or (args.duration is not None and args.duration <= 0):
        return {}, '--start-offset must be >= 0 and --duration > 0'
    if args.clock is not None and args.clock <= 0:
        return {}, '--clock HZ must be > 0'
    for r in args.regex + args.exclude_regex:
        try:
            re.compile(r)
        except re.error as exc:
            return {}, f'invalid regular expression {r!r}: {exc}'
    from .player import parse_remaps
    try:
        return parse_remaps(args.remap), None
    except ValueError as exc:
        return {}, str(exc)


def _logger(quiet: bool):
    """log(text) to stderr; with quiet only warnings and errors."""
    def log(text: str) -> None:
        if quiet and 'WARNING' not in text and 'ERROR' not in text:
            return
        print(text, file=sys.stderr, flush=True)
    return log


def _open_bag(args) -> tuple[BagReader | None, str | None]:
    """(reader, None), or (None, why the bag cannot be read): never a traceback for a bad bag."""
    try:
        return BagReader(args.bag, tolerant=args.recover), None
    except BagError as exc:
        return None, str(exc)
    except Exception as exc:  # noqa: BLE001 - never a traceback for a bad bag
        return None, f'{args.bag}: cannot be read ({type(exc).__name__}: {exc})'


def _print_reader_notes(reader: BagReader, recover: bool) -> None:
    """What the reader found wrong with the bag, and with --recover how much of it is played."""
    for note in reader.notes:
        print(f'{PROG}: {note}', file=sys.stderr, flush=True)
    if recover and reader.notes:
        print(f'{PROG}: --recover: playing the {reader.message_count} readable messages',
              file=sys.stderr, flush=True)


def _player_options(args, remap: dict):
    from .player import PlayerOptions
    return PlayerOptions(
        rate=args.rate, start_offset=args.start_offset, duration=args.duration, loop=args.loop,
        topics=args.topics, regex=args.regex, exclude_topics=args.exclude_topics,
        exclude_regex=args.exclude_regex, remap=remap, clock_hz=args.clock,
        qos_depth=args.qos_depth, delay=args.delay, wait_for_all_acked=args.wait_for_all_acked,
        wait_for_subscribers=args.wait_for_subscribers)


def _done_message(stats, loop: bool) -> str:
    return (f'[play] {"Interrupted" if stats.interrupted else "Done"}: published '
            f'{stats.published} messages in {stats.wall_time:.3f} s'
            + (f' ({stats.loops} loops)' if loop else '')
            + (f', at worst {stats.max_lag * 1e3:.1f} ms behind schedule'
               if stats.max_lag > 0.005 else ''))


def _play(args, ros_args: list[str], reader: BagReader, options, stop: StopFlag, log) -> int:
    """Publish the selected topics of the bag until done or stopped; the exit code. rclpy is shut down after."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .player import Player
    rclpy.init(args=['play'] + ros_args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = rclpy.create_node(args.node_name, start_parameter_services=False)
        player = Player(node, reader, options, log=log)
        if not player.selected_topics():
            return _error(f'{args.bag}: no topic of the bag matches the selection '
                          f'(bag topics: {", ".join(sorted(reader.topics)) or "none"})', 2)
        topics = player.setup()
        if not topics:
            return _error(f'{args.bag}: none of the selected topics can be played', 1)
        log(f'[play] Playing {args.bag}: {reader.message_count} messages, '
            f'{reader.duration / 1e9:.3f} s at rate {args.rate:g}'
            + (' (loop)' if args.loop else ''))
        try:
            stats = player.play(stop)
        except BagError as exc:
            return _error(str(exc), 1)
        log(_done_message(stats, args.loop))
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def main(argv=None) -> int:
    args_in = sys.argv[1:] if argv is None else list(argv)
    ros_free, ros_args = split_ros_args(args_in)
    args = build_parser().parse_args(ros_free)
    remap, problem = _check_arguments(args)
    if problem is not None:
        return _error(problem, 2)
    log = _logger(args.quiet)
    reader, problem = _open_bag(args)
    if problem is not None:
        return _error(problem, 1)
    _print_reader_notes(reader, args.recover)
    if args.info:
        print(reader.info_text())
        return 0
    options = _player_options(args, remap)
    stop = StopFlag()           # lock-free: set from the signal handler (cdlr_bag.signals)
    stop_on_signals(stop)
    return _play(args, ros_args, reader, options, stop, log)

if __name__ == '__main__':
    sys.exit(main())
