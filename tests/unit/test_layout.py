"""The package's floor plan (docs/design.md): every module imports only its own layer and
those below, there is no circle of imports, matplotlib stays in the figures, and every
public name -- today's and those of earlier releases -- resolves."""

import ast
import importlib
import pathlib
import subprocess
import sys
import warnings

import pytest

import cosserat_jax as cj

PACKAGE = pathlib.Path(cj.__file__).parent

# Module prefixes and their layers (docs/design.md); the longest prefix decides.
LAYERS = {
    "cosserat_jax._custom_types": 0, "cosserat_jax._misc": 0, "cosserat_jax._config": 0,
    "cosserat_jax._model": 1,
    "cosserat_jax._boundary": 2, "cosserat_jax._contact": 2, "cosserat_jax._system": 2, "cosserat_jax._potential": 2, "cosserat_jax._mass": 2,
    "cosserat_jax._damping": 2, "cosserat_jax._postprocess": 2, "cosserat_jax._padding": 2,
    "cosserat_jax._solution": 2,
    "cosserat_jax._solver": 3, "cosserat_jax._elastica": 3,
    "cosserat_jax._static": 4, "cosserat_jax._dynamics": 4, "cosserat_jax._vibration": 4,
    "cosserat_jax._continuation": 5, "cosserat_jax._batch": 5,
    "cosserat_jax._stability": 6, "cosserat_jax._fit": 6,
    "cosserat_jax.io": 7, "cosserat_jax.paper": 7,
    "cosserat_jax.figures": 8, "cosserat_jax.contrib": 8,
    "cosserat_jax.cli": 9,
    # the package itself and the earlier module names (thin re-exports) sit above everything
    "cosserat_jax": 10,
}
EARLIER_MODULES = ("problems", "motion", "spatial", "calibration", "plotting", "export", "problem_file",
                   "cosseratbench")


def _module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _layer(module: str) -> int:
    if module.split(".")[-1] in EARLIER_MODULES and module.count(".") == 1:
        return LAYERS["cosserat_jax"]
    best = max((p for p in LAYERS if module == p or module.startswith(p + ".")), key=len)
    return LAYERS[best]


def _imports(module: str) -> set:
    """The package modules `module` imports, at the top or inside functions."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                root = ".".join(base + ([node.module] if node.module else []))
            else:
                root = node.module or ""
            # `from pkg import sub` imports the submodule where one exists
            names = [f"{root}.{a.name}" if f"{root}.{a.name}" in MODULES else root for a in node.names]
        else:
            continue
        out |= {n for n in names if n == "cosserat_jax" or n.startswith("cosserat_jax.")}
    return {m for m in out if m in MODULES} - {module}


GRAPH = {m: _imports(m) for m in MODULES}


def test_no_module_imports_a_higher_layer():
    bad = [(m, i) for m, deps in GRAPH.items() for i in deps if _layer(i) > _layer(m)]
    assert not bad, f"imports of a higher layer: {bad}"


def test_every_module_has_a_layer():
    # a new top-level module must be placed in LAYERS (else it would count as the package)
    for m in MODULES:
        if m != "cosserat_jax" and m.count(".") == 1 and m.split(".")[1] not in EARLIER_MODULES:
            assert any(m == p or m.startswith(p + ".") for p in LAYERS if p != "cosserat_jax"), m


def test_no_circle_of_imports():
    # the package __init__ files re-export their own modules: a package importing its
    # submodules is not a circle, so edges into a package's own __init__ are left out
    def edges(m):
        return {d for d in GRAPH[m] if not m.startswith(d + ".")}

    state = {}

    def visit(m, stack):
        state[m] = "open"
        for d in edges(m):
            if state.get(d) == "open":
                raise AssertionError(f"circle of imports: {' -> '.join(stack + [m, d])}")
            if d not in state:
                visit(d, stack + [m])
        state[m] = "done"

    for m in MODULES:
        if m not in state:
            visit(m, [])


def test_only_the_figures_import_matplotlib():
    users = {m for m, p in MODULES.items() if "matplotlib" in {
        (n.module or "").split(".")[0] if isinstance(n, ast.ImportFrom) else a.name.split(".")[0]
        for n in ast.walk(ast.parse(p.read_text())) if isinstance(n, (ast.Import, ast.ImportFrom))
        for a in (n.names if isinstance(n, ast.Import) else [None])}}
    assert users == {"cosserat_jax.figures.plotting"}
    # and importing the library, its problems, files, figure runner and CLI loads none
    code = ("import sys, cosserat_jax, cosserat_jax.paper, cosserat_jax.io, cosserat_jax.figures, cosserat_jax.cli; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_importing_the_library_loads_neither_diffrax_nor_optax():
    # issue 27 item 6: dynamics and fitting are imported on first use of their names
    code = ("import sys, cosserat_jax as cj; before = {'diffrax' in sys.modules, 'optax' in sys.modules}; "
            "from cosserat_jax._dynamics import simulate; from cosserat_jax._fit import fit; "
            "print(before == {False}, cj.simulate is simulate, cj.fit is fit, 'diffrax' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True", "True", "True"]
    # the names read on first use are those the source declares for type checkers and the docs
    tree = ast.parse((PACKAGE / "__init__.py").read_text())
    declared = {a.asname or a.name for n in ast.walk(tree) if isinstance(n, ast.If)
                and getattr(n.test, "id", None) == "TYPE_CHECKING"
                for m in n.body if isinstance(m, ast.ImportFrom) for a in m.names}
    assert declared == set(cj._LAZY) and set(cj._LAZY) <= set(cj.__all__) <= set(dir(cj))
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        cj.simulat  # noqa: B018


def test_every_public_name_resolves_and_is_documented():
    assert cj.__all__ == sorted(cj.__all__)
    for name in cj.__all__:
        obj = getattr(cj, name)
        if callable(obj) and not isinstance(obj, type(cj.RESULTS.successful)):
            assert obj.__doc__, f"cosserat_jax.{name} has no docstring"


# The public names of the release before this layout (its __all__ and its public modules):
# a contract with the users' code, kept working.
EARLIER_ALL = (
    "AbstractMaterial BEAM_FREE_FREE_K BlockTridiagonal Boundary DYNAMICS_RESULTS Damping DenseNewton "
    "ElasticaSolution ElementReference FitError FitResult HOURGLASS_CONTROL_K INCOMPRESSIBLE_BULK_RATIO "
    "INERTIA_PRESETS Kinematics LoadPath MassOperator MooneyRivlin NeoHookean PAD_MULTIPLE PaperPsi Path "
    "QuadraticPsi RESULTS ReferenceRod Rod SECTION_SHAPES Section SpecialPoint StVenantKirchhoff "
    "StaticSolution TangentBlocks Trajectory Vibration angular_momentum arc_rod attach_equilibrium "
    "axial_stretches bending_stiffness block_tridiagonal_solve clamp_curvature continue_between "
    "continue_homotopy continue_load continue_parameter curved_rod damping_forces director_inertia "
    "director_velocities dissipation_rate dissipative_couples elastica elastica_directors elastica_exact "
    "element_couples element_directors element_energies element_energy element_kinematics element_stress "
    "fit free_matrices galerkin_constants gravity_work helix_rod hourglass_indicator implicit_solver "
    "internal_forces kinetic_energy linear_momentum make_rod mass_operator min_jacobian moment_work "
    "natural_frequencies nodal_stretches padded_elements paper_constants path_frequencies "
    "path_planar_stability planar_stability pseudo_arclength relative_mse rod_kinematics rotation_matrix "
    "sampled_rod section_angle section_couples section_moments simulate solve_batch solve_equilibrium "
    "straight_rod strain_energy strains switch_branch tangent_blocks torsion_function total_potential"
).split()
EARLIER_MODULE_NAMES = {
    "problems": "CantileverResult FIG9_LOADS HOURGLASS_CONTROL_K RESULTS RingTorsionResult SENSITIVITY_PARAMETERS "
                "branch_one branch_segment buckling cantilever cantilever_boundary cantilever_observables "
                "cantilever_sensitivity cantilever_sweep compressed_elastica_kappa0 continue_with_stability "
                "cosserat_curled_branch critical_load_ratio curled_by_moment curled_sides elastica_branches "
                "euler_load fig11_table fig11c_table fig8_table fig9_states paper_rod ring_chain ring_element "
                "rod_kinematics_J solve_on_segment torsion_chain torsion_element uniaxial",
    "motion": "CLAMPED_FREE_ROOTS FREE_FREE_ROOTS KINDS ReleaseResult beam_root bernoulli_euler_hz mode_kind "
              "released_cantilever rigid_velocity signal_frequency support_boundary thrown_rod vibration",
    "spatial": "GREENHILL_CLAMPED HOURGLASS_CONTROL_K HelicalSpring TwistedRod critical_twist end_torque helical_spring "
               "helical_spring_compliance lateral_deflection spring_response spring_stiffness_ratio "
               "twisted_postbuckling twisted_rod",
    "calibration": "BEAM_FREE_FREE_K COARSE_LOADS FitReport TRUE_CONSTANTS calibrate_coarse coarse_tip_error "
                   "constants_observable fit_torsion_k3 fit_y44 gauss_newton recover_constants "
                   "saint_venant_torsion_constant torsional_stiffness",
    "plotting": "figure10 figure11c figure3 figure7 figure8 figure9 figure_centerlines figure_fitting "
                "figure_ring_torsion figure_vibration plot_rod_3d",
    "export": "save_npz save_vtp section_corners",
    "problem_file": "ENDS Problem ProblemFileError load_problem parse_problem solve_problem",
    "cosseratbench": "CosseratJaxSolver HOURGLASS_CONTROL_K INCOMPRESSIBLE_BULK_RATIO PATH_POINTS "
                     "STABILITY_FRACTION critical_drive element_d1 highest_frequency nodal_frames",
}


def test_the_earlier_public_names_still_work():
    missing = [n for n in EARLIER_ALL if n not in cj.__all__ or not hasattr(cj, n)]
    assert not missing
    for module, names in EARLIER_MODULE_NAMES.items():
        mod = importlib.import_module(f"cosserat_jax.{module}")
        assert not [n for n in names.split() if not hasattr(mod, n)], module
    # the same objects as their new homes
    assert importlib.import_module("cosserat_jax.problems").cantilever is cj.paper.cantilever
    assert importlib.import_module("cosserat_jax.problem_file").load_problem is cj.io.load_problem


def test_the_earlier_keyword_shorthands_warn_and_work():
    rod = cj.make_rod(cj.straight_rod(2))
    b = cj.Boundary.free(rod.reference).clamp(0).load(-1, "d0", [1.0e4, 0.0, 0.0])
    new = cj.solve_equilibrium(rod, b, stepping=cj.LoadStepping(steps=2, max_newton=10), check=None)
    with pytest.warns(DeprecationWarning, match="stepping=LoadStepping"):
        old = cj.solve_equilibrium(rod, b, load_steps=2, max_newton=10, check_tangent=False)
    assert bool(old.converged) and float(abs(old.X - new.X).max()) == 0.0  # the same program and data
    with pytest.raises(TypeError, match="not beside it"):
        cj.solve_equilibrium(rod, b, stepping=cj.LoadStepping(), load_steps=2)
    with pytest.raises(TypeError, match="unexpected keyword"):
        cj.solve_equilibrium(rod, b, loadsteps=2)
    with pytest.raises(ValueError, match="tangent='dense' chooses the default solver"):
        cj.solve_equilibrium(rod, b, solver=cj.DenseNewton(rtol=1e-10, atol=1e-10), tangent="dense")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the objects themselves warn of nothing
        cj.LoadStepping(steps=3), cj.DirectSolve(), cj.TangentCheck(), cj.PseudoArclength(ds=0.1)
    for bad, match in ((lambda: cj.LoadStepping(steps=0), "steps must be an integer >= 1"),
                       (lambda: cj.LoadStepping(min_increment=0.0), "min_increment must be finite and > 0"),
                       (lambda: cj.DirectSolve(max_newton=0), "max_newton must be an integer >= 1"),
                       (lambda: cj.TangentCheck(singular_tol=-1.0), "singular_tol must be finite and > 0"),
                       (lambda: cj.PseudoArclength(max_points=1), "max_points must be an integer >= 2")):
        with pytest.raises(ValueError, match=match):
            bad()
