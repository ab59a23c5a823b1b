"""calibrate: a recorded calibration session in, a calibrated robot YAML and its report out.

    calibrate BAG --out robot_calibrated.yaml [--robot robot.yaml] [--report FILE] [--pulley-model swivel|point]
              [--fix NAME ...] [--no-priors] [--min-poses N]

Reads the encoders, load cells and tracker of BAG (cdlr_calibration.bagdata), finds the static
holds, fits (cdlr_calibration.pipeline) and writes the robot file (cdlr_calibration.output)
and the report (default: OUT with .report.yaml). A bag that cannot calibrate (empty, a
missing stream, a cable slack throughout, too few poses, recorded with another robot file
than --robot: pipeline.check_robot) is refused with exit code 2 and a message naming what
is missing; nothing is written then.
"""
from __future__ import annotations

import argparse
import os
import sys

PROG = 'calibrate'


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description='Calibrate the CDLR from a recorded calibration session '
                                 '(docs/calibration.md).')
    ap.add_argument('bag', help='bag directory (or .mcap file) of a calibration session')
    ap.add_argument('--out', required=True, help='the calibrated robot YAML to write')
    ap.add_argument('--robot', default=None, help='the nominal robot YAML (default: the packaged robot.yaml)')
    ap.add_argument('--report', default=None, help='the report YAML (default: OUT with .report.yaml)')
    ap.add_argument('--pulley-model', choices=('swivel', 'point'), default='swivel',
                    help='swivel: pulleys of fitted radius on the robot file\'s entry axes (default); point: r_p = 0')
    ap.add_argument('--fix', nargs='*', default=[], metavar='NAME',
                    help='parameters or groups held at their nominal value (e.g. tilt, compliance, gain_3)')
    ap.add_argument('--no-priors', action='store_true',
                    help='no priors on the load cells and the tilt (the data alone; see docs/calibration.md)')
    ap.add_argument('--min-poses', type=int, default=None, help='fewest fit poses accepted (default 12)')
    return ap


def _report_path(out: str, report: str | None) -> str:
    if report:
        return report
    root, _ = os.path.splitext(out)
    return root + '.report.yaml'


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from cdlr_model.config import ConfigError, load_config, resolve_config_path

    from .bagdata import read_bag, recorded_robot
    from .estimator import CalibrationError, FitOptions
    from .output import format_report, report_dict, write_report, write_robot_yaml
    from .pipeline import DEFAULT_PRIORS, MIN_POSES, calibrate_recording, check_robot
    robot_file = os.path.abspath(resolve_config_path(args.robot))
    try:
        nominal = load_config(args.robot)
        robot_messages = check_robot(recorded_robot(args.bag), nominal, robot_file, args.bag)
        for text in robot_messages:
            print(f'{PROG}: {text}', file=sys.stderr)
        rec = read_bag(args.bag)
        fixed = tuple(args.fix) + (('pulley_radius',) if args.pulley_model == 'point' else ())
        options = FitOptions(fixed=fixed, priors={} if args.no_priors else dict(DEFAULT_PRIORS))
        outcome = calibrate_recording(rec, nominal, options=options, pulley_model=args.pulley_model,
                                      min_poses=args.min_poses or MIN_POSES)
    except (CalibrationError, ConfigError, ValueError) as exc:
        print(f'{PROG}: {exc}; no robot file written', file=sys.stderr)
        return 2
    print(format_report(outcome))
    try:
        write_robot_yaml(args.out, nominal, outcome, source=args.bag)
    except ConfigError as exc:
        print(f'{PROG}: the calibrated robot is not a valid robot file ({exc}); no robot file written',
              file=sys.stderr)
        return 2
    report = _report_path(args.out, args.report)
    robot = {'file': robot_file, 'fingerprint': nominal.fingerprint(),
             'checked': next((t for t in robot_messages if t.startswith('warning:')), 'the bag was recorded with it')}
    write_report(report, {**report_dict(outcome, args.bag), 'robot': robot})
    print(f'wrote {args.out} and {report}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
