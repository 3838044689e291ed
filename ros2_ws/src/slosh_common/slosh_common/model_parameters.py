"""The pouring-system description on a node: ``model_file``, ``liquid_level``, ``model_id``.

Every slosh node calls :func:`declare_model_parameters` once (docs/INTERFACES.md):

- ``model_file`` (read-only string; "" = the packaged description, or a shipped name such as
  ``compact_arm``) is loaded and validated by :mod:`slosh_model.description`; a bad file stops
  the node at start with the key and the reason;
- ``liquid_level`` (m, h_s; default the file's) overrides the file's level and recomputes m_p,
  l_p and eta_c (:func:`slosh_model.liquid.at_liquid_level`). The node says when a new
  level may be taken (``refuse``: a reason, or '') and what to do with it (``on_change``);
- ``model_id`` (read-only string) is the short hash of the file's resolved values. Given as an
  override it is a check: the node refuses to start unless its description resolves to it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from slosh_common.parameter_spec import ParameterSpec
from slosh_model.description import Description, DescriptionError, load_description
from slosh_model.liquid import at_liquid_level
from slosh_model.parameters import ModelConfig, parameter_file_path

MODEL_FILE, LIQUID_LEVEL, MODEL_ID = 'model_file', 'liquid_level', 'model_id'

MODEL_FILE_DESCRIPTION = ("Pouring-system description (YAML of slosh_model's schema, or a "
                          "shipped name such as 'compact_arm'); '' = the packaged Table I.")


@dataclass
class NodeModel:
    """The description a node runs: the file's, and the configuration at the current level."""

    description: Description
    config: ModelConfig
    """At ``liquid_level`` (what the node computes with now)."""
    model_file: str

    @property
    def model_id(self) -> str:
        """Short hash of the file's resolved values (the ``model_id`` parameter)."""
        return self.description.model_id

    @property
    def liquid_level(self) -> float:
        """h_s in force, m."""
        return self.config.system.h_s


def declare_model_parameters(node: Node, *,
                             refuse: Callable[[], str] | None = None,
                             on_change: Callable[[ModelConfig], None] | None = None
                             ) -> NodeModel:
    """Declare the three parameters on ``node``, load its description and watch the level.

    Parameters
    ----------
    node : the node (``model_file`` may already be declared by its own table).
    refuse : returns the reason a new ``liquid_level`` cannot be taken now ('' = it can).
    on_change : receives the configuration at a newly accepted level.

    Raises
    ------
    slosh_model.description.DescriptionError
        A description that cannot be used, a bad level, or a ``model_id`` it does not match.
    """
    if not node.has_parameter(MODEL_FILE):
        node.declare_parameter(MODEL_FILE, '', ParameterDescriptor(
            description=MODEL_FILE_DESCRIPTION, read_only=True))
    model_file = str(node.get_parameter(MODEL_FILE).value)
    try:
        description = load_description(model_file or parameter_file_path())
    except DescriptionError as error:
        raise DescriptionError(f'model_file {model_file!r}: {error.key}', error.reason) from None
    system = description.config.system
    level = node.declare_parameter(LIQUID_LEVEL, system.h_s, ParameterDescriptor(
        description=f'Liquid level at rest h_s [m], in (0, h_t = {system.h_t:g}); overrides '
                    "the description's and recomputes m_p, l_p and eta_c.",
        additional_constraints=f'0 < liquid_level < h_t = {system.h_t:g} m')).value
    if isinstance(level, int) and not isinstance(level, bool):
        level = float(level)
    if not isinstance(level, float):
        raise DescriptionError(LIQUID_LEVEL, f'must be a double (m), got {level!r}')
    given_id = node.declare_parameter(MODEL_ID, description.model_id, ParameterDescriptor(
        description='Short hash of the resolved description (read-only; given, it is a '
                    'check the description must pass).', read_only=True)).value
    if given_id != description.model_id:
        raise DescriptionError(MODEL_ID, f'{description.source} resolves to '
                               f'{description.model_id}, not the given {given_id!r}')
    model = NodeModel(description=description,
                      config=at_liquid_level(description.config, level),
                      model_file=model_file)

    def check(parameters: Sequence[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name != LIQUID_LEVEL:
                continue
            reason = _level_reason(parameter.value, description) or (refuse() if refuse
                                                                     else '')
            if reason:
                return SetParametersResult(successful=False,
                                           reason=f'liquid_level refused: {reason}')
        return SetParametersResult(successful=True)

    def apply(parameters: Sequence[Parameter]) -> None:
        for parameter in parameters:
            if parameter.name == LIQUID_LEVEL:
                model.config = at_liquid_level(description.config, float(parameter.value))
                if on_change is not None:
                    on_change(model.config)

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(apply)
    return model


def _level_reason(value: Any, description: Description) -> str:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f'must be a double (m), got {value!r}'
    try:
        at_liquid_level(description.config, float(value))
    except DescriptionError as error:
        return error.reason
    return ''


def describe(model: NodeModel) -> str:
    """One log line of the resolved values a node runs with."""
    s, design = model.config.system, model.config.design
    return (f"model '{model.model_file or 'packaged'}' (model_id {model.model_id}): arm "
            f'l1={s.l1:g} l2={s.l2:g} m1={s.m1:g} m2={s.m2:g}; tank R={s.R:g} h_t={s.h_t:g} '
            f'm_t={s.m_t:g}; liquid h_s={s.h_s:g} m_p={s.m_p:.4g} l_p={s.l_p:.4g}; '
            f'eta_c={design.critical_angle:.4f} rad; torque_limits='
            f'{[round(v, 2) for v in design.torque_limits]} N m; grasp path '
            f'{list(model.config.grasp_path.start)} -> {list(model.config.grasp_path.end)}')


def description_defaults(specs: Sequence[ParameterSpec],
                         values: Mapping[str, Any]) -> tuple[ParameterSpec, ...]:
    """``specs`` whose defaults for the names in ``values`` come from the description."""
    return tuple(replace(spec, default=spec.coerce(values[spec.name]))
                 if spec.name in values else spec for spec in specs)


def design_defaults(config: ModelConfig) -> dict[str, Any]:
    """Return the controller-side parameters the description sets.

    Gains, k1, k2, the u limits, the motor limits and the robot's joint names (its
    ``joint_map``).
    """
    design = config.design
    f1, f2, f3 = design.paper_gains
    return {'gains.p': f1, 'gains.i': f3, 'gains.d': f2, 'k1': design.k1, 'k2': design.k2,
            'torque_limits': tuple(design.torque_limits),
            'motor_limits': tuple(design.motor_limits),
            'joint_names': tuple(config.joint_map.names)}
