"""Shared test set-up: the repository root on sys.path, the reference scene, and what each test
needs.

Marks.  Every test is marked ``yade`` (it runs YADE, or a command or table that does),
``lammps`` (it runs ``lmp``), both, or else ``engine_free``.  A test file marks its tests
itself (``pytestmark = pytest.mark.yade`` or a decorator), or ``ENGINE_TESTS`` below marks
them: per file, the engines and the tests that need them (None: every test of the file).
A new test that runs an engine belongs in that table (or carries its mark).
Select with ``-m``, e.g. ``pytest -m engine_free``.

A missing engine skips its tests with the reason shown (``-rs`` in pytest.ini): YADE is
missing when ``import yadelib.engine`` fails in this interpreter (checked once, in a fresh
process, when the first YADE test runs), LAMMPS when its executable
(``yadelib.lammps.LMP``, ``$YADELIB_LMP`` or ``lmp``) is not on PATH.  On a machine with both
engines nothing is skipped.
"""
import os
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import pytest  # noqa: E402

REFERENCE_SCENE = os.path.join(ROOT, "experiments", "scenes", "reference.toml")
ENGINES = ("yade", "lammps")

# file: [(engines, test names or None for every test of the file), ...]
ENGINE_TESTS = {
    "test_batchrun.py": [
        (("yade",), (
            "test_a_cell_that_is_not_python_is_an_error_of_its_row_with_an_error_json",
            "test_the_study_command_exits_non_zero_and_lists_the_failed_rows",
            "test_run_study_exits_non_zero_when_yade_batch_exits_0_with_failed_rows",
        )),
    ],
    "test_compare.py": [
        (("yade", "lammps"), (
            "test_command_runs_both_engines_on_a_tiny_scene_and_a_rerun_reuses_the_runs",
        )),
    ],
    "test_contact_laws.py": [
        (("yade",), None),
    ],
    "test_deposition.py": [
        (("yade",), (
            "test_small_scene_settles_with_every_particle",
            "test_bed_height_is_that_of_a_random_packing",
            "test_insertion_honours_the_size_distribution",
            "test_particles_that_cross_the_periodic_sides_come_back",
            "test_contact_list_is_consistent_with_the_geometry",
            "test_saved_bed_loads_where_yade_cannot_be_imported",
            "test_provenance_records_the_run",
            "test_sphere_arrays_read_each_body_s_state",
            "test_walled_box_keeps_every_particle_inside",
            "test_a_run_that_cannot_settle_ends_not_settled_with_its_data",
            "test_yade_batch_gives_one_result_per_row_and_keeps_going_past_a_bad_row",
            "test_energy_tracking_agrees_with_the_potential_energy_released",
        )),
    ],
    "test_distributed.py": [
        (("lammps",), (
            "test_lammps_on_two_ranks_settles_the_scene_with_every_particle",
        )),
        (("yade",), (
            "test_yade_on_two_mpi_processes_settles_with_every_particle_and_contacts_that_match_the_geometry",
        )),
    ],
    "test_hard_cases.py": [
        (("yade",), None),
    ],
    "test_lammps.py": [
        (("lammps",), (
            "test_the_small_test_scene_runs_in_lammps_with_every_particle",
            "test_small_scene_settles_and_reads_back_into_a_bed",
            "test_lammps_tsuji_collision_returns_the_scene_restitution",
            "test_lammps_tsuji_restitution_is_independent_of_size_and_speed",
            "test_hertz_history_gamma_gives_the_restitution_at_the_reference_speed_and_size",
            "test_elastic_impact_in_lammps_matches_hertz_with_kn_four_thirds_e_star",
            "test_hertz_with_our_kn_is_lammps_hertz_material",
            "test_inserted_particles_have_the_scene_velocity_or_the_pour_fall_speed",
            "test_walled_box_keeps_every_sphere_inside",
            "test_a_failing_lammps_run_raises_with_lammps_error_message",
            "test_a_crowded_insertion_volume_is_reported_with_lammps_warning",
        )),
    ],
    "test_law_registry.py": [
        (("yade",), (
            "test_yade_builds_and_runs_the_new_law",
        )),
    ],
    "test_layers.py": [
        (("yade",), (
            "test_the_run_finishes_every_layer",
            "test_each_layer_is_levelled_to_its_target_plane",
            "test_lower_layers_keep_their_particles",
            "test_no_particle_is_lost_or_duplicated",
            "test_the_levelled_stack_stays_in_the_simulation",
            "test_numbers_are_computed_for_every_layer",
            "test_files_and_report",
            "test_resume_extends_a_finished_run_from_the_saved_simulation",
            "test_report_and_numbers_need_no_yade",
            "test_an_underfilled_layer_is_kept_whole",
        )),
    ],
    "test_lammps_spread.py": [
        (("lammps",), (
            "test_every_particle_is_accounted_for_through_a_lammps_pass",
            "test_the_lammps_layer_is_measured_by_the_shared_analysis",
            "test_a_gap_above_the_heap_leaves_it_unchanged_in_lammps",
            "test_a_counter_rotating_lammps_roller_spreads_a_layer_and_conserves_the_particles",
            "test_the_command_writes_the_bed_the_layer_and_the_page_and_refuses_a_finished_folder",
        )),
    ],
    "test_provenance.py": [
        (("yade", "lammps"), (
            "test_a_yade_bed_and_a_lammps_bed_carry_the_same_keys",
        )),
        (("yade",), (
            "test_yade_particle_steps_are_the_particles_present_summed_over_every_step",
            "test_a_deposition_runs_yade_with_the_scene_s_threads_and_records_them",
            "test_a_yade_already_running_with_other_threads_is_named_and_recorded",
        )),
        (("lammps",), (
            "test_lammps_particle_steps_follow_its_insertion_steps",
        )),
    ],
    "test_recoater.py": [
        (("yade",), None),
    ],
    "test_resume.py": [
        (("yade",), (
            "test_a_run_killed_five_times_and_resumed_ends_with_the_uninterrupted_bed",
            "test_resume_refuses_a_changed_scene_naming_the_fields",
            "test_a_new_run_into_a_folder_with_a_checkpoint_is_refused",
            "test_resume_without_a_checkpoint_says_so",
            "test_resume_of_a_finished_run_leaves_its_bed_alone",
        )),
    ],
    "test_study.py": [
        (("yade",), None),  # the tables are read with yade.utils.TableParamReader
    ],
}


def engines_of(item) -> set:
    """The engines a collected test needs: its own marks, else ENGINE_TESTS."""
    own = {name for name in ENGINES if item.get_closest_marker(name) is not None}
    if own:
        return own
    found = set()
    for engines, names in ENGINE_TESTS.get(os.path.basename(str(item.fspath)), ()):
        if names is None or item.originalname in names:
            found |= set(engines)
    return found


def missing_reason(engine: str):
    """Why ``engine`` cannot run here, or None when it can."""
    if engine == "yade":
        done = subprocess.run([sys.executable, "-c", "import yadelib.engine"], cwd=ROOT, capture_output=True,
                              text=True, timeout=120, env=dict(os.environ, OMP_NUM_THREADS="1"))
        if done.returncode == 0:
            return None
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        return f"YADE cannot be imported by {sys.executable} (python3-yade; run with /usr/bin/python3): {last}"
    from yadelib.lammps import LMP

    if shutil.which(LMP):
        return None
    return f"LAMMPS executable '{LMP}' not found on PATH (Debian package lammps, or set YADELIB_LMP)"


_REASONS = {}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        engines = engines_of(item)
        for name in sorted(engines):
            item.add_marker(getattr(pytest.mark, name))
        if not engines:
            item.add_marker(pytest.mark.engine_free)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Skip a test whose engine is missing, saying why (each engine checked once, when the first
    of its tests runs)."""
    why = []
    for name in ENGINES:
        if item.get_closest_marker(name) is not None:
            if name not in _REASONS:
                _REASONS[name] = missing_reason(name)
            if _REASONS[name]:
                why.append(_REASONS[name])
    if why:
        pytest.skip("; ".join(why))


@pytest.fixture
def reference_scene():
    from yadelib.config import load_scene

    return load_scene(REFERENCE_SCENE)


def synthetic_bed(scene, rng_seed, status="settled"):
    """A random bed of 150 spheres of the scene's PSD (sequential deposition, not a DEM bed)
    carrying the scene and ``status``, as a batch row saves one."""
    import numpy as np

    from yadelib import psd
    from yadelib.synthetic import sequential_deposition

    rng = np.random.default_rng(rng_seed)
    d = psd.sample_diameters(scene.powder.components[0].size_distribution, 150, rng)
    bed = sequential_deposition(d / 2, scene.box.length_x, scene.box.length_y, rng, height=scene.box.height)
    bed.scene = scene.to_dict()
    bed.status = status
    return bed


def write_table(path, header, rows):
    """A yade-batch table at ``path`` (a pathlib.Path): the ``header`` names, then one line per row,
    columns two spaces apart."""
    lines = ["  ".join(header)] + ["  ".join(str(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")
