// The ranges of the Find Path search's parameters (the spec's "ga" message),
// stated once (core/param_range.h): ValidateGaParams (core/ga.h) checks
// GaParams against them and the job spec's validation checks the spec's ga
// fields against them. Field names are the spec's: GaParams::tournament is
// ga.tournament_probability.
#ifndef GAGA_CORE_GA_RANGES_H_
#define GAGA_CORE_GA_RANGES_H_

#include "core/param_range.h"

namespace gaga {

inline constexpr char kGaPrefix[] = "ga.";
inline constexpr ParamRange kGaPopulation{"population", 2, 1000000, true, true, "", true};
inline constexpr ParamRange kGaIterations{"iterations", 1, 10000000, true, true, "", true};
inline constexpr ParamRange kGaCrossover{"crossover", 0, 1, true, true};
inline constexpr ParamRange kGaMutation{"mutation", 0, 64, true, true};
inline constexpr ParamRange kGaTournamentProbability{"tournament_probability", 0, 1, true, true};
inline constexpr ParamRange kGaStopAfterStaleIterations{"stop_after_stale_iterations", 0, 10000000, true, true, "",
                                                        true};
// The hip height the fitness holds the body at, cm (spec only; core takes any).
inline constexpr ParamRange kGaTargetHeightCm{"target_height_cm", 0, 100000, false, true};

}  // namespace gaga

#endif  // GAGA_CORE_GA_RANGES_H_
