"""The plant of the paper's simulator (Sec. 4): servos, motors, speed-to-voltage, aerodynamics,
wind and sensors, as pure NumPy functions of (state, input, parameters).

Each module's docstring gives its state layout, units and exact equations; parameters are
packed from a :class:`tiltcopter.Vehicle` by ``servo_params``, ``motor_params``,
``aero_params``, ``imu_params`` and ``pose_params``.
"""

from .aero import (AeroParams, AeroTable, aero_params, aero_wrench, airspeed_B, hull_drag_table,
                   hover_drag, interpolate_table, linear_drag, load_aero_table, rotor_drag_wrench,
                   write_aero_table)
from .esc import speed_to_voltage
from .motor import (MotorParams, check_step, electrical_power, electrical_time_constant, esc_voltage,
                    friction_torque, motor_derivative, motor_params, motor_project, propeller_load,
                    quasi_static_current, reference_limits, speed_derivative, speed_lag_derivative,
                    speed_time_constant, steady_state_voltage, supply_current)
from .run import ComponentRun, MotorRun, ServoRun, run_component, simulate_motor, simulate_servo
from .sensors import (STREAM_IMU, STREAM_POSE, STREAM_WIND, ImuParams, ImuSamples, PoseParams, PoseSamples,
                      bias_step, draw_normals, imu_initial_bias, imu_measure, imu_params, pose_measure,
                      pose_params, rotvec_to_quat, sample_imu, sample_pose, specific_force, vehicle_rng,
                      vehicle_rngs)
from .servo import (ServoParams, bandwidth_ratio, servo_acceleration, servo_derivative, servo_params,
                    servo_project, servo_reaction_torque)
from .wind import (WIND_STATE_SIZE, Wind, WindFilter, dryden_low_altitude, wind_filter, wind_initial_state,
                   wind_step, wind_velocity_W)

__all__ = [
    # servo
    "ServoParams", "servo_params", "servo_derivative", "servo_project", "servo_acceleration",
    "servo_reaction_torque", "bandwidth_ratio",
    # motor and the E block
    "MotorParams", "motor_params", "propeller_load", "friction_torque", "esc_voltage", "quasi_static_current",
    "motor_derivative", "speed_derivative", "speed_lag_derivative", "motor_project", "reference_limits",
    "steady_state_voltage", "speed_time_constant", "electrical_time_constant", "electrical_power",
    "supply_current", "check_step", "speed_to_voltage",
    # aerodynamics and wind
    "AeroTable", "AeroParams", "aero_params", "load_aero_table", "interpolate_table", "linear_drag",
    "aero_wrench", "airspeed_B", "hull_drag_table", "write_aero_table", "rotor_drag_wrench", "hover_drag",
    "Wind", "WindFilter", "dryden_low_altitude", "wind_filter", "wind_initial_state", "wind_step",
    "wind_velocity_W", "WIND_STATE_SIZE",
    # sensors
    "STREAM_IMU", "STREAM_POSE", "STREAM_WIND", "vehicle_rng", "vehicle_rngs", "draw_normals",
    "ImuParams", "imu_params", "specific_force", "imu_initial_bias", "bias_step", "imu_measure",
    "ImuSamples", "sample_imu", "PoseParams", "pose_params", "rotvec_to_quat", "pose_measure",
    "PoseSamples", "sample_pose",
    # component runs
    "run_component", "ComponentRun", "simulate_servo", "ServoRun", "simulate_motor", "MotorRun",
]
