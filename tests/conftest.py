"""Test-suite policy: in CI (``CI`` set, as ``.ci/run`` runs) a skipped test is a failure; every
test has a timeout (``timeout`` in pyproject.toml, pytest-timeout); ``-m "not slow"`` is the quick
subset.

Tests that need gcc (compiled CasADi code) or Chromium (browser checks of the viewer) skip on a
developer's machine that lacks them; ``tests/setup.sh`` installs both, so in CI a skip means a
broken set-up and must not pass silently.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from crane_pin.cli import _single_threaded_blas

# BLAS in one thread, as the CLI runs it (crane_pin.cli._single_threaded_blas: the matrices are
# small, two threads on two cores thrash): measured on the identification coverage test, 22.6
# -> 11.2 s CPU. Before any test module imports numpy (crane_pin.cli imports it lazily).
_single_threaded_blas()

_skipped: list[str] = []

#: Test modules marked ``slow`` as a whole, and why: each starts a dask cluster, a browser, a C
#: compiler, fresh interpreters or server processes, or runs closed loops of the NMPC. A single
#: slow test elsewhere carries ``@pytest.mark.slow`` itself.
SLOW_MODULES = {
    "test_sweep_runner.py": "dask LocalCluster",
    "test_sweep_fastpath.py": "compiles the CasADi twin with gcc",
    "test_symbolic_codegen.py": "compiles generated C code with gcc",
    "test_symbolic_lanes.py": "compiles generated C code with gcc, builds an NMPC",
    "test_view_browser.py": "headless Chromium",
    "test_processes.py": "server processes killed by signals",
    "test_import_direction.py": "one fresh interpreter per package",
    "test_crane_mpc.py": "closed-loop NMPC runs",
    "test_crane_mpc_cranes.py": "closed-loop NMPC runs",
    "test_crane_mpc_derivatives.py": "NMPC derivatives on several cranes",
    "test_multirope_study.py": "the rope study end to end",
    "test_study_forecast.py": "the forecast study end to end",
    "test_mujoco_crosscheck.py": "a second physics engine",
}


#: Single tests marked ``slow`` by their measured time: every test of the quick subset that took
#: ~0.9 s or more (wall [s], in ``python -m pytest -m "not slow" --junitxml`` on the loaded 2-core
#: machine, load ~9, where wall was ~3x CPU; the first test of a module carries its imports).
#: Keyed by module, then by test id (``name[params]`` for one parametrisation).
SLOW_TESTS: dict[str, dict[str, float]] = {
    'test_analysis_lqr_modes.py': {
        'test_chain_mode_frequencies_match_free_simulation': 19.1,
        'test_cli_json_has_the_required_keys': 3.6,
        'test_cli_writes_plots_and_summary': 22.0,
        'test_lqr_loop_has_the_lqr_guaranteed_margins[acceleration]': 3.8,
        'test_lqr_loop_has_the_lqr_guaranteed_margins[force]': 4.0,
        'test_margins_of_a_known_loop': 1.4,
    },
    'test_bad_input.py': {
        'test_trajectory_files_are_written_whole_and_a_truncated_one_is_refused[.csv]': 0.85,
        'test_simulate_and_analyze_read_one_wind_grammar': 14.4,
    },
    'test_carriages.py': {
        'test_the_compiled_engine_brakes_and_drives_as_the_pinocchio_path[braked-wind]': 2.0,
        'test_the_compiled_engine_brakes_and_drives_as_the_pinocchio_path[driven-wind]': 2.0,
        'test_the_compiled_engine_brakes_and_drives_as_the_pinocchio_path[driven-move]': 2.0,
        'test_the_compiled_engine_brakes_and_drives_as_the_pinocchio_path[braked-slip]': 2.0,
        'test_cli_says_so_with_brakes_and_drives_too[braked]': 1.2,
        'test_cli_says_so_with_brakes_and_drives_too[driven]': 1.2,
        'test_braked_carriages_hold_in_20_m_s_wind': 11.5,
        'test_buffers_stop_a_carriage_at_the_rail_end': 3.5,
        'test_cli_says_so_and_records_the_brake_force': 3.3,
        'test_free_carriages_stop_on_the_rail_end_buffers': 1.8,
    },
    'test_cli_lazy.py': {
        'test_a_command_parses_its_values_without_pydantic': 5.1,
        'test_an_unexpected_error_is_one_line_not_a_traceback': 1.4,
        'test_arguments_show_their_name_not_a_python_type': 2.5,
        'test_help_and_version_import_no_command_and_a_command_only_its_module': 4.9,
    },
    'test_fused_iteration.py': {
        'test_the_shipyard_gantry_fused_iteration_equals_the_calls_one_by_one': 2.4,
    },
    'test_daqp_c.py': {
        'test_the_2d_benchmark_qp_and_closed_loop_equal_the_python_package': 4.3,
        'test_the_c_kkt_check_of_a_casadi_condensed_qp_equals_the_casadi_one': 3.0,
        'test_qp_options_are_checked_against_daqps_settings': 2.4,
        'test_the_shipyard_gantry_qp_equals_the_python_package': 1.8,
        'test_caps_and_injected_failures_are_counted_on_either_path[c]': 1.3,
        'test_caps_and_injected_failures_are_counted_on_either_path[python]': 1.3,
        'test_the_own_ldp_update_gives_daqps_answers': 1.7,
        'test_a_failed_layout_check_or_build_falls_back_to_the_python_package[build]': 1.3,
        'test_a_failed_layout_check_or_build_falls_back_to_the_python_package[layout]': 1.3,
        'test_a_failed_layout_check_or_build_falls_back_to_the_python_package[constants]': 1.2,
        'test_the_layout_check_runs_in_a_child_and_its_answer_is_cached': 3.9,
    },
    'test_daqp_screen.py': {
        'test_the_2d_closed_loop_is_the_same_with_and_without_screening': 2.7,
    },
    'test_estimator.py': {
        'test_ekf_is_consistent_on_its_own_model[0.0]': 5.2,
        'test_ekf_is_consistent_on_its_own_model[12.0]': 3.4,
        'test_in_turbulence_the_hook_wind_comes_from_the_sway_not_the_anemometer': 2.8,
        'test_lqr_under_the_ekf_off_the_one_link_twin[shipyard_gantry_4rope]': 4.0,
        'test_lqr_under_the_ekf_off_the_one_link_twin[shipyard_gantry_chain]': 2.6,
        'test_noise_free_sensors_reproduce_the_true_state': 39.8,
        'test_off_the_one_link_twin_the_estimator_needs_a_reduced_model'
        '[shipyard_gantry_4rope-hangs its block from 4 ropes]': 1.6,
        'test_the_estimator_runs_on_the_mpcs_reduced_model_of_a_4rope_block': 7.4,
        'test_trajectory_file_gains_the_estimated_columns': 2.3,
        'test_in_steady_wind_the_hook_estimate_has_no_bias[shipyard_gantry]': 1.6,
        'test_in_steady_wind_the_hook_estimate_has_no_bias[shipyard_gantry_4rope]': 1.7,
    },
    'test_foreign_crane.py': {
        'test_every_command_on_the_foreign_crane': 12.9,
        'test_mpc_on_the_foreign_crane_equals_the_shipped_one[shipyard_gantry-auto-2.0]': 1.5,
        'test_mpc_on_the_foreign_crane_equals_the_shipped_one[shipyard_gantry_chain-twin-0.3]':
            9.7,
    },
    'test_identify.py': {
        'test_cli_identify_writes_json': 55.5,
        'test_recovers_friction_within_five_percent': 124.3,
        'test_rollout_at_the_true_parameters_is_the_simulation': 14.1,
        'test_rollout_refines_its_substeps_where_a_carriage_meets_its_buffer': 7.6,
        'test_rollout_jacobian_is_the_derivative_of_its_states_compiled_or_not': 2.7,
    },
    'test_identify_coverage.py': {
        'test_a_parameter_the_record_does_not_excite_is_said_so': 39.8,
        'test_hook_wind_for_every_body_is_biased': 52.1,
    },
    'test_integration_accuracy.py': {
        'test_a_recorded_gusty_wind_keeps_the_bar_and_costs_no_rejected_steps': 3.6,
        'test_compiled_closed_loop_equals_the_pinocchio_path['
        'gust:6:8:t0=1:rise=2@60-1e-10-1e-08]': 2.3,
        'test_three_link_rope_with_three_different_link_angles[1]': 1.7,
        'test_a_library_recorded_by_other_code_is_rebuilt_not_loaded': 0.9,
        'test_compiled_closed_loop_equals_the_pinocchio_path[const:6@60-1e-10-1e-09]': 5.1,
        'test_compiled_closed_loop_equals_the_pinocchio_path['
        'gust:6:8:t0=1:rise=2@60-1e-10-1e-06]': 7.2,
        'test_compiled_closed_loop_equals_the_pinocchio_path['
        'gust:6:8:t0=1:rise=2@60-None-1e-05]': 2.7,
        'test_multi_rope_block_runs_on_pinocchio_to_the_same_bar': 4.8,
        'test_foreign_named_cad_crane_started_in_all_modes[shipyard_gantry_chain-0.05]': 6.0,
        'test_shipped_eight_link_chain_started_in_all_modes': 3.1,
        'test_tolerance_is_a_convergence_knob': 1.5,
        # measured at load ~4 (the forked fixture's cases, one by one)
        'test_three_link_rope_with_three_different_link_angles[2]': 1.7,
        'test_one_link_swung_wide_in_both_planes': 3.5,
        'test_inteco_with_its_stiff_coulomb_friction': 5.3,
    },
    'test_laws.py': {
        'test_every_drag_use_calls_the_law': 1.1,
        'test_every_friction_use_calls_the_law': 1.1,
        'test_every_sway_use_calls_the_law': 1.1,
    },
    'test_metrics.py': {
        'test_a_run_started_in_equilibrium_stays_still': 2.3,
    },
    'test_mpc_core.py': {
        'test_benchmark_closed_loop_matches_other_stacks': 21.0,
        'test_constraints_hold_along_closed_loop': 25.4,
        'test_hard_path_constraint_holds_and_solvers_agree': 9.9,
        'test_lq_case_matches_riccati[sqp-rti]': 2.3,
        'test_lq_case_matches_riccati[sqp]': 2.2,
        'test_lq_receding_horizon_follows_lqr_closed_loop': 4.0,
        'test_soft_sway_limit_holds_when_it_can': 39.0,
        'test_timeout_applies_shifted_previous_plan_and_is_counted': 19.0,
        'test_warm_start_outlives_the_solver_buffer_and_a_late_answer_is_dropped': 4.4,
    },
    'test_mpc_qp.py': {
        'test_daqp_warm_start_from_the_shifted_working_set_reduces_qp_iterations': 1.1,
        'test_qpoases_warm_start_reduces_qp_iterations': 1.1,
        'test_a_reset_controller_repeats_a_fresh_one[qpoases]': 0.9,
        'test_a_reset_controller_repeats_a_fresh_one[None]': 3.0,
        'test_a_reset_controller_repeats_a_fresh_one[osqp]': 3.8,
        'test_capped_qp_returns_a_feasible_input_or_falls_back[full]': 4.1,
        'test_capped_qp_returns_a_feasible_input_or_falls_back[sparse]': 1.8,
        'test_capped_qp_returns_a_feasible_input_or_falls_back[blocked]': 1.5,
        'test_move_blocking_condenses_to_the_blocked_projection_of_the_unblocked_qp[1]': 2.1,
        'test_move_blocking_condenses_to_the_blocked_projection_of_the_unblocked_qp[3]': 2.1,
        'test_move_blocking_options': 1.5,
        'test_default_is_structured_and_condensing_follows_size': 3.0,
        'test_external_linearisation_equals_the_casadi_jacobian': 4.0,
        'test_full_and_sparse_agree_with_the_general_sparse_rti': 6.3,
        'test_rate_augmentation_equals_the_coupled_rate_penalty[full]': 2.8,
        'test_rate_augmentation_equals_the_coupled_rate_penalty[sparse]': 3.1,
        'test_warm_start_reduces_qp_iterations': 2.5,
    },
    'test_multirope.py': {
        'test_tensions_stay_positive_and_drift_bounded_in_gusty_wind': 69.3,
    },
    'test_multirope_analysis.py': {
        'test_analyze_command_on_a_multi_rope_block_in_wind': 3.7,
    },
    'test_multirope_assembly.py': {
        'test_assembled_start_conserves_energy[shipyard_gantry_2rope-q01]': 2.6,
        'test_assembled_start_conserves_energy[shipyard_gantry_4rope-q00]': 3.9,
        'test_stats_and_sweeps_on_a_displaced_multi_rope_start': 1.5,
    },
    'test_multirope_equilibrium.py': {  # load ~5: every test solves the plant's equilibria
        'test_reduced_model_drag_equilibrium_is_the_plants[shipyard_gantry_2rope]': 0.7,
        'test_reduced_model_drag_equilibrium_is_the_plants[shipyard_gantry_4rope]': 1.1,
        'test_parallel_ropes_drag_equilibrium_in_closed_form': 0.6,
        'test_open_loops_in_the_compliance_equilibrium_are_a_caveat': 6.2,
        'test_four_parallel_ropes_in_oblique_wind_start_at_rest_in_their_equilibrium[25.0-45.0]':
            0.9,
        'test_an_equilibrium_beyond_a_drive_limit_is_said': 1.0,
    },
    'test_multirope_modes.py': {
        'test_four_parallel_ropes_sway_like_one_rope_of_that_length': 10.0,
        'test_inclined_reeving_raises_sway_and_twist_as_predicted[2-2.0]': 9.9,
        'test_inclined_reeving_raises_sway_and_twist_as_predicted[4-2.0]': 12.9,
        'test_parallel_ropes_at_the_corners_twist_at_root_three_times_sway': 3.7,
    },
    'test_properties.py': {
        'test_any_spec_hangs_still_in_still_air': 1.2,
        'test_drag_points_along_the_relative_air_velocity_and_scales_quadratically': 3.3,
    },
    'test_reference_models.py': {
        'test_hanging_chain_bessel_values_and_convergence': 3.3,
    },
    'test_rti_expansion.py': {
        'test_the_c_expansion_equals_the_casadi_post_on_the_chain_twin': 11.7,
        'test_the_c_expansion_equals_the_casadi_post_on_the_shipyard_gantry': 1.8,
    },
    'test_sensors.py': {
        'test_noise_has_its_standard_deviation': 2.5,
    },
    'test_simulation.py': {
        'test_two_link_chain_with_light_rope_tends_to_the_simple_pendulum': 1.3,
        'test_static_sway_angle_in_steady_wind': 1.0,
        'test_small_angle_period[25.0]': 0.9,
        'test_energy_drift_60s_free_swing_lab_scale': 0.9,
        'test_rk4_default_step_hook_error_lab_pendulum': 17.4,
        'test_rk4_default_step_hook_error_shipyard_gantry': 11.8,
    },
    'test_study_models.py': {
        'test_cli_writes_the_table': 8.2,
        'test_eight_state_model_equals_ten_state_with_the_rope_held': 4.1,
        'test_heavy_rope_chain_converges_at_the_rate_of_its_discretisation': 19.0,
        'test_models_of_a_foreign_named_urdf_use_its_roles': 2.7,
        'test_multirope_crane_is_the_finest_model_and_sets_the_equivalent_length': 6.1,
        'test_nonlinear_period_is_the_elliptic_one_and_the_linear_row_misses_it': 2.5,
        'test_small_amplitude_still_air_models_agree_to_the_linearisation_error': 5.1,
        'test_ten_state_model_follows_the_hoist': 4.8,
        'test_validity_sweep_on_one_axis': 7.5,
    },
    'test_sweep_cli.py': {
        'test_sweep_then_envelope': 4.8,
    },
    'test_sweep_envelope.py': {
        'test_save_writes_table_and_plot': 2.9,
    },
    'test_sweep_task.py': {
        'test_a_controller_from_mpc_runs_and_reports_its_statistics': 1.2,
        'test_physics_core_does_not_import_mpc': 2.9,
    },
    'test_symbolic_twin.py': {
        'test_twin_wind_and_friction_terms_matter[shipyard_gantry_chain]': 1.2,
        'test_twin_wind_per_body_matches_numeric': 1.2,
    },
    'test_view_cli.py': {
        'test_plot_command': 14.3,
        'test_view_html': 1.4,
    },
    'test_view_plots.py': {
        'test_no_solve_time_plot_without_statistics': 7.0,
        'test_report_plots_written_as_png_and_svg': 17.5,
        'test_sway_plot_shows_the_drag_equilibrium_with_the_crane': 10.5,
    },
    'test_view_scene.py': {
        'test_crane_inferred_from_csv_joint_names': 1.9,
        'test_notebook_html_holds_plot_and_offline_viewer': 2.7,
    },
    'test_view_server.py': {
        'test_port_in_use_is_a_clear_error': 15.0,
        'test_server_listens_on_loopback_only': 10.8,
    },
    'test_wind_cli.py': {
        'test_wind_writes_the_field_at_each_point': 2.8,
    },
    'test_wind_field.py': {
        'test_default_tolerances_keep_the_hook_within_the_bar_in_spatial_turbulence': 4.2,
        'test_a_run_whose_lattice_would_not_fit_is_refused_before_it_starts': 1.9,
        'test_a_travelling_point_keeps_series_only_along_its_path': 1.3,
        'test_the_compiled_lookup_equals_the_numpy_path': 4.2,
    },
    'test_wind_forecast.py': {
        'test_ar2_predicts_a_sinusoid': 2.8,
        'test_ar_beats_persistence_on_turbulence_over_2_to_5_s[1]': 9.8,
        'test_ar_beats_persistence_on_turbulence_over_2_to_5_s[5]': 13.0,
        'test_ar_fits_gauss_markov_and_reaches_optimal_error': 12.4,
        'test_kalman_is_never_worse_than_persistence_on_held_out_turbulence[21]': 3.8,
        'test_kalman_is_never_worse_than_persistence_on_held_out_turbulence[22]': 3.3,
        'test_upwind_lead_from_the_cross_correlation_is_the_records_travel_time': 7.3,
        'test_upwind_noise_degrades_its_skill_by_the_noise': 2.8,
        'test_upwind_on_decorrelated_turbulence_is_no_worse_than_persistence': 23.1,
        'test_upwind_without_noise_on_a_frozen_field_equals_perfect_over_its_lead': 6.2,
    },
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in SLOW_MODULES or item.name in SLOW_TESTS.get(item.path.name, ()):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def daqp_lib():
    """casadi's DAQP through its C API (:func:`mpc.nmpc.condensing.daqp_library`), built once;
    the DAQP tests fail, not skip, if it does not load (they skip without gcc)."""
    from mpc.nmpc import condensing

    out = condensing.daqp_library()
    assert out is not None, condensing._DAQP.get("why")
    return out


#: gcc flags of :func:`unoptimised_nmpc_builds`.
UNOPTIMISED_FLAGS = ("-O0", "-fPIC", "-shared")


@pytest.fixture(scope="module")
def unoptimised_nmpc_builds() -> Iterator[None]:
    """The NMPC's compiled functions (``mpc.nmpc.rti.FLAGS``: linearisation, QP data, post
    step) built at gcc -O0, for a test that checks what they compute, not how fast, on
    configurations few other tests build (the flags are in the cache key, so a configuration
    another test compiles at the default flags is built twice). gcc's time drops 3-10x
    (the forecast study's sparse QP data, 1.2 MB of C: 77 -> 7-11 s CPU) for calls ~2x slower
    (0.11 -> 0.23 ms CPU there). Module-scoped, so that a module's shared controllers are
    built under it too."""
    from mpc.nmpc import rti

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rti, "FLAGS", UNOPTIMISED_FLAGS)
        yield


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        _skipped.append(f"{report.nodeid}: {reason}")


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if os.environ.get("CI") and _skipped and exitstatus == 0:
        session.exitstatus = 1


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    if os.environ.get("CI") and _skipped:
        terminalreporter.write_line("CI: skipped tests count as failures (tests/setup.sh "
                                    "installs what they need):", red=True)
        for line in _skipped:
            terminalreporter.write_line(f"  {line}", red=True)
