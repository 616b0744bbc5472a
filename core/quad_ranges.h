// The ranges of the quadrupedal parameters (the spec's "quad" message),
// stated once (core/param_range.h): QuadProblem::Build and AnimateQuadGait
// (core/quad.h) check theirs against them and the job spec's validation
// checks the spec's quad fields against them.
//
// trunk_tolerance_deg: (0, 45] is the range of the spec's value. A job that
// leaves it out takes the angular resolution (up to 90 deg), so core, which
// sees only the resolved tolerance, checks its lower end alone.
#ifndef GAGA_CORE_QUAD_RANGES_H_
#define GAGA_CORE_QUAD_RANGES_H_

#include "core/param_range.h"

namespace gaga {

inline constexpr char kQuadPrefix[] = "quad.";
inline constexpr ParamRange kQuadIpsilateralPhase{"ipsilateral_phase", 0, 1, true, false};
inline constexpr ParamRange kQuadTrunkToleranceDeg{"trunk_tolerance_deg", 0, 45, false, true};
inline constexpr ParamRange kQuadTrunkBoxCm{"trunk_box_cm", 0, 10000, false, true};
inline constexpr ParamRange kQuadTrunkMediolateralSamples{"trunk_mediolateral_samples", 1, 201, true, true, "", true};
inline constexpr ParamRange kQuadTrunkDorsoventralSamples{"trunk_dorsoventral_samples", 1, 201, true, true, "", true};
inline constexpr ParamRange kQuadForeTargetHeightCm{"fore_target_height_cm", 0, 100000, false, true};
inline constexpr ParamRange kQuadPoseGrid{"pose_grid", 0, 1, true, true};

}  // namespace gaga

#endif  // GAGA_CORE_QUAD_RANGES_H_
