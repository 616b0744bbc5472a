// The job-spec parameters the submit form offers, with default, unit and range
// as documented in proto/gaga/v1/job.proto (keep the two in step). Empty
// inputs are left out of the spec, so the server applies its defaults.
// type: number | int | select | bool; range: text shown to the user;
// bipedOnly: the options of a select the server refuses for a quadrupedal job
// (the form disables them for that kind).

export const BIPED_SECTIONS = [
  { key: 'explore', title: 'Explore Space (§4)', fields: [
    { name: 'angular_resolution_deg', label: 'Angular resolution', unit: 'deg', def: '5', range: '(0, 90]', type: 'number' },
    { name: 'translational_resolution_cm', label: 'Translational resolution', unit: 'cm', def: '5', range: '(0, 1000]', type: 'number' },
    { name: 'sampling_rule', label: 'Sampling rule', def: 'spec', type: 'select', options: ['spec', 'dissertation'] },
  ] },
  { key: 'organize', title: 'Organize Space (§5-§7)', fields: [
    { name: 'duty_factor', label: 'Duty factor', def: '0.6', range: '(0.5, 1)', type: 'number' },
    { name: 'tolerance_deg', label: 'Sibling tolerance', unit: 'deg', def: 'the angular resolution', range: '(0, 45]', type: 'number' },
    { name: 'step_length_hip_heights', label: 'Step length', unit: 'hip heights', def: "the model's", range: '(0, 10]', type: 'number' },
    { name: 'step_length_cm', label: 'Step length (overrides)', unit: 'cm', def: 'unset', range: '(0, 10000]', type: 'number' },
    { name: 'step_width_cm', label: 'Step width', unit: 'cm', def: 'neutral stance width', range: '[0, 10000]', type: 'number' },
    { name: 'box_count', label: 'Boxes along travel', def: '50', range: '[2, 1000]', type: 'int' },
  ] },
  { key: 'ga', title: 'Find Path: genetic algorithm (§8-§9)', fields: [
    { name: 'population', label: 'Population', def: '1000', range: '[2, 1000000]', type: 'int' },
    { name: 'iterations', label: 'Iterations', def: '10000', range: '[1, 10000000]', type: 'int' },
    { name: 'crossover', label: 'Crossover probability', def: '0.1', range: '[0, 1]', type: 'number' },
    { name: 'mutation', label: 'Relative mutation', unit: 'bits per candidate', def: '0.5', range: '[0, 64]', type: 'number' },
    { name: 'tournament_probability', label: 'Tournament probability', def: '0.9', range: '[0, 1]', type: 'number' },
    { name: 'seed', label: 'Random seed', def: '1', range: 'integer >= 0', type: 'int' },
    { name: 'target_height_cm', label: 'Target root height H', unit: 'cm', def: 'the hip height', range: '(0, 100000]', type: 'number' },
    { name: 'best_selection', label: 'Best selection (hill climbing)', def: 'off', type: 'bool' },
    { name: 'optimizer', label: 'Search', def: 'ga', type: 'select', options: ['ga', 'exact'] },
    { name: 'stop_after_stale_iterations', label: 'Patience (stop after stale iterations)', unit: 'iterations', def: '0', range: '[0, 10000000]', type: 'int' },
    { name: 'report_optimum', label: 'Report the optimum and the GA\'s gap', def: 'on', type: 'bool' },
  ] },
  { key: 'ga.weights', title: 'Fitness weights (§8)', fields: [
    { name: 'pitch', label: 'Pitch weight', def: '5', range: '[0, 1000]', type: 'number' },
    { name: 'yaw', label: 'Yaw weight', def: '2', range: '[0, 1000]', type: 'number' },
    { name: 'roll', label: 'Roll weight', def: '1', range: '[0, 1000]', type: 'number' },
    { name: 'vertical', label: 'Vertical weight', def: '1', range: '[0, 1000]', type: 'number' },
    { name: 'lateral', label: 'Lateral weight', def: '1', range: '[0, 1000]', type: 'number' },
    { name: 'fdof', label: 'FDOF weight', def: '1', range: '[0, 1000]', type: 'number' },
  ] },
  { key: 'animate', title: 'Animate Path (§10)', fields: [
    { name: 'frames_per_cycle', label: 'Frames per cycle', def: '100', range: '[8, 100000]', type: 'int' },
    { name: 'step_height_hip_heights', label: 'Mid-swing step height', unit: 'hip heights', def: '0.1', range: '(0, 1]', type: 'number' },
    { name: 'cycle_seconds', label: 'Cycle duration', unit: 's', def: '1', range: '(0, 1000]', type: 'number' },
  ] },
];

// Quadrupedal parameters (QuadParams): {"model": "dog", "quad": {...}}. The
// hind pair's organize parameters default to the top-level organize section;
// quad.hind.* and quad.fore.* override them per pair. Field names are checked
// against job.proto by tests/web/params_test.mjs.
export const QUAD_SECTION = { key: 'quad', title: 'Quadrupedal gait (§11)', fields: [
  { name: 'ipsilateral_phase', label: 'Ipsilateral phase p', def: '0.5', range: '[0, 1)', type: 'number' },
  { name: 'trunk_tolerance_deg', label: 'Trunk tolerance', unit: 'deg', def: 'the angular resolution', range: '(0, 45]', type: 'number' },
  { name: 'trunk_box_cm', label: 'Trunk match distance', unit: 'cm', def: 'the larger organize box', range: '(0, 10000]', type: 'number' },
  { name: 'trunk_mediolateral_samples', label: 'Trunk samples, mediolateral', def: '21', range: '[1, 201]', type: 'int' },
  { name: 'trunk_dorsoventral_samples', label: 'Trunk samples, dorsoventral', def: '21', range: '[1, 201]', type: 'int' },
  { name: 'fore_target_height_cm', label: 'Fore target root height H', unit: 'cm', def: 'the fore hip height', range: '(0, 100000]', type: 'number' },
  { name: 'pose_grid', label: 'Pose grid', unit: 'fraction of the trunk rule', def: '0.5', range: '[0, 1]', type: 'number' },
  { name: 'hind.duty_factor', label: 'Hind duty factor', def: '0.6', range: '(0.5, 1)', type: 'number' },
  { name: 'hind.step_length_hip_heights', label: 'Hind step length', unit: 'hip heights', def: "the model's", range: '(0, 10]', type: 'number' },
  { name: 'fore.duty_factor', label: 'Fore duty factor', def: '0.6', range: '(0.5, 1)', type: 'number' },
  { name: 'fore.step_length_hip_heights', label: 'Fore step length', unit: 'hip heights', def: 'hind stride x fore duty factor', range: '(0, 10]', type: 'number' },
  { name: 'fore.step_length_cm', label: 'Fore step length (overrides)', unit: 'cm', def: 'unset', range: '(0, 10000]', type: 'number' },
] };

// Study parameters ({"base": spec, "sweep": [{"field", "values"}], "repeats"}).
export const SWEEP_FIELDS = [
  'ga.tournament_probability', 'ga.crossover', 'ga.mutation', 'ga.population', 'ga.iterations',
  'ga.weights.pitch', 'ga.weights.yaw', 'ga.weights.roll', 'ga.weights.lateral', 'ga.weights.vertical', 'ga.weights.fdof',
  'explore.angular_resolution_deg', 'organize.box_count', 'organize.step_length_hip_heights', 'quad.ipsilateral_phase',
];
