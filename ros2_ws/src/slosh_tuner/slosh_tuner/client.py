"""``slosh-tune``: call ``/slosh_tuner/tune_pid`` and print the result as a table."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

EPILOG = '''\
equivalent service call:
  ros2 service call /slosh_tuner/tune_pid slosh_msgs/srv/TunePID \\
    "{seed: 1, apply_to: '/slosh_controller'}"

examples:
  slosh-tune --seed 1
  slosh-tune --seed 1 --apply /slosh_controller
  slosh-tune --seed 2 --lower -1 -0.5 -1 --upper 1 0.5 1 --max-evaluations 4000 --strict
  slosh-tune --model-file compact_arm --liquid-level 0.10 --apply /slosh_controller
  slosh-tune --seed 1 --plot tuning.png
  slosh-tune --volume 2.2e-3 --backward-start-angle -0.75   # after pouring 20 %
'''

REPORTS = (('linear', 'paper_linear', 'linear (Section III run)'),
           ('nonlinear_forward', 'paper_nonlinear_forward', 'nonlinear forward tilt'),
           ('nonlinear_backward', 'paper_nonlinear_backward', 'nonlinear backward tilt'))


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``slosh-tune``."""
    parser = argparse.ArgumentParser(
        prog='slosh-tune', description='Tune the sloshing controller\'s PID gains with the '
        'metaheuristic of Section III (service /slosh_tuner/tune_pid).', epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    parser.add_argument('--max-evaluations', type=int, default=0,
                        help='linear candidate evaluations (0 = default)')
    parser.add_argument('--budget', type=float, default=0.0,
                        help='time budget in s (0 = default)')
    parser.add_argument('--lower', type=float, nargs=3, metavar=('F1', 'F2', 'F3'),
                        help='lower corner of the initial box (default: the paper\'s)')
    parser.add_argument('--upper', type=float, nargs=3, metavar=('F1', 'F2', 'F3'),
                        help='upper corner of the initial box')
    parser.add_argument('--operating-point', type=float, help='q_t0 in rad (default -eta_c)')
    parser.add_argument('--max-imag', type=float,
                        help="i_m in 1/s (default: the tuner's description's design.max_imag; "
                             "15 for the paper's Table I)")
    parser.add_argument('--torque-limits', type=float, nargs=3, metavar=('U1', 'U2', 'U3'),
                        help="u_p,i in N m (default: the tuner's description's "
                             'design.torque_limits)')
    parser.add_argument('--model', choices=('locked', 'full'), default='locked',
                        help='linear model (default locked)')
    parser.add_argument('--skip-nonlinear', action='store_true',
                        help='skip the nonlinear verification')
    parser.add_argument('--refine-evaluations', type=int, default=0,
                        help='nonlinear refinement candidates (default 64)')
    parser.add_argument('--skip-refinement', action='store_true',
                        help="the paper's procedure only: no nonlinear refinement")
    parser.add_argument('--strict', action='store_true',
                        help='reject gains whose slowest mode oscillates; always verify')
    parser.add_argument('--apply', default='', metavar='NODE',
                        help='node whose gains.p/i/d receive the result, e.g. /slosh_controller')
    parser.add_argument('--model-file', default='', metavar='FILE',
                        help='description the tuner must run (YAML or shipped name): its '
                             'model_id is checked first, and its paper_gains are shown')
    fill = parser.add_mutually_exclusive_group()
    fill.add_argument('--liquid-level', type=float, metavar='H',
                      help="h_s in m to tune at (default: the tuner's liquid_level)")
    fill.add_argument('--volume', type=float, metavar='V',
                      help="m^3 of liquid to tune at: the pour's end state, whose m_p, l_p, "
                           'pivot and eta_c follow the volume (docs/OUTPOURING.md)')
    parser.add_argument('--backward-start-angle', type=float, metavar='Q_T',
                        help='q_t in rad at which the backward tilt starts, e.g. the pouring '
                             'angle (default -eta_c)')
    parser.add_argument('--plot', type=Path, metavar='FILE',
                        help='write a PNG of the search: candidates in (f1, f2, f3) '
                             'projections, best settling time against evaluations')
    parser.add_argument('--timeout', type=float, default=300.0,
                        help='s to wait for the service and its answer (default 300)')
    return parser


def make_request(args: argparse.Namespace):
    """TunePID.Request of the parsed options."""
    from slosh_msgs.srv import TunePID
    request = TunePID.Request()
    request.seed = args.seed
    request.max_evaluations = args.max_evaluations
    request.time_budget = args.budget
    request.lower_bounds = list(args.lower or [])
    request.upper_bounds = list(args.upper or [])
    request.operating_point = [] if args.operating_point is None else [args.operating_point]
    request.max_imag = [] if args.max_imag is None else [args.max_imag]
    request.torque_limits = list(args.torque_limits or [])
    request.linear_model = args.model
    request.skip_nonlinear_verification = args.skip_nonlinear
    request.strict = args.strict
    request.refine_evaluations = args.refine_evaluations
    request.skip_refinement = args.skip_refinement
    request.apply_to = args.apply
    request.liquid_level = [] if args.liquid_level is None else [args.liquid_level]
    request.volume = [] if args.volume is None else [args.volume]
    request.backward_start_angle = ([] if args.backward_start_angle is None
                                    else [args.backward_start_angle])
    request.return_candidates = args.plot is not None
    return request


def write_plot(path: Path, args: argparse.Namespace, response) -> Path:
    """Write the search plot of ``response`` (:mod:`slosh_tuner.search_plot`)."""
    from slosh_model.description import load_config
    from slosh_tuner.design import initial_box
    from slosh_tuner.search_plot import write_search_plot
    config = load_config()
    lower, upper = ((args.lower, args.upper) if args.lower is not None
                    else initial_box(config))
    chosen = (response.f1, response.f2, response.f3) if response.success else None
    return write_search_plot(
        path, response.candidates, response.candidates_feasible,
        response.candidates_settling_time, response.history_evaluations,
        response.history_best_settling_time, lower, upper, chosen,
        config.design.paper_gains,
        title=f'slosh-tune --seed {args.seed}: {response.evaluations} evaluations, '
              f'{response.feasible_evaluations} feasible')


def _number(value: float, digits: int = 4) -> str:
    if isinstance(value, float) and math.isnan(value):
        return '-'
    if isinstance(value, float) and math.isinf(value):
        return 'inf'
    return f'{value:.{digits}f}'


def format_response(response, model_file: str = '') -> str:
    """Format the response as a table: gains, margins, timings, ours vs the paper's."""
    from slosh_model.description import load_config
    f1p, f2p, f3p = load_config(model_file or None).design.paper_gains
    if response.message.startswith('refused'):
        return f'FAILED: {response.message}'
    lines = [f'{"success" if response.success else "FAILED"}: {response.message}', '',
             f'{"gains":<28}{"ours":>14}{"paper":>14}',
             f'{"p = f1":<28}{_number(response.p):>14}{_number(f1p):>14}',
             f'{"i = f3":<28}{_number(response.i):>14}{_number(f3p):>14}',
             f'{"d = f2":<28}{_number(response.d):>14}{_number(f2p):>14}']
    for ours_name, paper_name, title in REPORTS:
        ours, paper = getattr(response, ours_name), getattr(response, paper_name)
        lines += ['', f'{title:<28}{"ours":>14}{"paper":>14}']
        rows = [('feasible', str(ours.feasible), str(paper.feasible)),
                ('settling time [s]', _number(ours.settling_time, 3),
                 _number(paper.settling_time, 3)),
                ('max |eta| [rad]', _number(ours.max_abs_eta), _number(paper.max_abs_eta)),
                ('eta margin [rad]', _number(ours.eta_margin, 5), _number(paper.eta_margin, 5)),
                ('max |q_t| [rad]', _number(ours.max_abs_tank_angle),
                 _number(paper.max_abs_tank_angle)),
                ('tank margin [rad]', _number(ours.tank_margin, 5),
                 _number(paper.tank_margin, 5))]
        for k in range(3):
            rows.append((f'max |u{k + 1}| [N m]', _number(ours.max_abs_generalized_force[k], 2),
                         _number(paper.max_abs_generalized_force[k], 2)))
        for k in range(3):
            rows.append((f'u{k + 1} margin [N m]', _number(ours.torque_margin[k], 2),
                         _number(paper.torque_margin[k], 2)))
        if ours_name == 'linear':
            rows += [('max |Im(pole)| [1/s]', _number(ours.max_abs_imag, 3),
                      _number(paper.max_abs_imag, 3)),
                     ('slowest Re(pole) [1/s]', _number(ours.slowest_real_part, 4),
                      _number(paper.slowest_real_part, 4))]
        rows.append(('violations', ' ' + (ours.violations or '-'),
                     ' ' + (paper.violations or '-')))
        lines += [f'{name:<28}{a:>14}{b:>14}' for name, a, b in rows]
    lines += ['', f'evaluations {response.evaluations}, feasible {response.feasible_evaluations}'
              f', elapsed {response.elapsed:.2f} s']
    if response.apply_message:
        lines.append(f'apply: {"applied" if response.applied else "NOT applied"} - '
                     f'{response.apply_message}')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Call the service; print the table; exit 0 on success, 1 on failure, 2 on no answer."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from slosh_common.spin import stop_on_signals
    from slosh_msgs.srv import TunePID
    args, ros_args = build_parser().parse_known_args(argv)
    # Ctrl-C raises KeyboardInterrupt here, not through rclpy's handler (slosh_common.spin).
    stop_on_signals()
    rclpy.init(args=[sys.argv[0], *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node('slosh_tune_client')
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            client = node.create_client(TunePID, '/slosh_tuner/tune_pid')
            if not client.wait_for_service(timeout_sec=min(args.timeout, 10.0)):
                print('slosh-tune: service /slosh_tuner/tune_pid not available '
                      '(is slosh-tuner running?)', file=sys.stderr)
                return 2
            reason = _model_mismatch(node, executor, args)
            if reason:
                print(f'slosh-tune: {reason}', file=sys.stderr)
                return 2
            future = client.call_async(make_request(args))
            executor.spin_until_future_complete(future, timeout_sec=args.timeout)
            if not future.done():
                print(f'slosh-tune: no answer within {args.timeout:g} s', file=sys.stderr)
                return 2
            response = future.result()
            print(format_response(response, args.model_file))
            if args.plot is not None and not response.message.startswith('refused'):
                print(f'plot: {write_plot(args.plot, args, response)}')
            return 0 if response.success else 1
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
    except KeyboardInterrupt:
        return 130
    finally:
        rclpy.try_shutdown()


def _model_mismatch(node, executor, args: argparse.Namespace) -> str:
    """'' unless ``--model-file`` is given and /slosh_tuner runs another description."""
    if not args.model_file:
        return ''
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    from slosh_model.description import DescriptionError, load_description
    try:
        expected = load_description(args.model_file).model_id
    except DescriptionError as error:
        return f'--model-file: {error}'
    client = AsyncParameterClient(node, '/slosh_tuner')
    future = client.get_parameters(['model_id'])
    executor.spin_until_future_complete(future, timeout_sec=min(args.timeout, 10.0))
    if not future.done() or not future.result().values:
        return 'no model_id from /slosh_tuner'
    running = parameter_value_to_python(future.result().values[0])
    if running != expected:
        return (f'/slosh_tuner runs model_id {running!r}, but {args.model_file} resolves to '
                f'{expected!r}: start the tuner with -p model_file:={args.model_file}')
    return ''


if __name__ == '__main__':
    raise SystemExit(main())
