#include "client/summary.h"

#include <algorithm>
#include <cstdarg>
#include <cstdio>

namespace gaga {
namespace {

[[gnu::format(printf, 2, 3)]] void Appendf(std::string* out, const char* fmt, ...) {
  char buf[512];
  va_list args;
  va_start(args, fmt);
  const int n = std::vsnprintf(buf, sizeof buf, fmt, args);
  va_end(args);
  if (n > 0) out->append(buf, static_cast<size_t>(std::min<int>(n, sizeof buf - 1)));
}

}  // namespace

std::string ResultSummary(const v1::JobResult& r) {
  std::string s;
  const auto& e = r.explore();
  Appendf(&s, "%s %s limbs\n", r.model().c_str(), r.limb().c_str());
  auto cached = [&](const char* stage) {
    for (const auto& st : r.stages())
      if (st.stage() == stage && st.cached()) return " (cached)";
    return "";
  };
  Appendf(&s, "  explore   %llu samples, hip height %.1f cm, %.3f s%s\n",
          static_cast<unsigned long long>(e.sample_count()), e.hip_height_cm(), e.seconds(), cached("explore"));
  if (r.has_organize()) {
    const auto& o = r.organize();
    Appendf(&s, "  organize  %llu constrained, %llu back, max slice %llu; step %.1f cm, stride %.1f cm, box %.1f cm, %.3f s%s\n",
            static_cast<unsigned long long>(o.constrained_count()), static_cast<unsigned long long>(o.back_count()),
            static_cast<unsigned long long>(o.max_slice_count()), o.step_length_cm(), o.stride_cm(), o.box_cm(),
            o.seconds(), cached("organize"));
  }
  if (r.has_gait()) {
    const auto& g = r.gait();
    const auto& t = g.error_terms();
    const auto& ob = g.observables();
    Appendf(&s, "  gait      fitness %.6g (%u-bit candidates, best at iteration %u, %.3f s)\n", g.fitness(),
            g.candidate_bits(), g.best_iteration(), g.find_path_seconds());
    Appendf(&s, "  errors    pitch %.2f yaw %.2f roll %.2f vertical %.2f lateral %.2f fdof %.2f (total %.2f)\n",
            t.pitch(), t.yaw(), t.roll(), t.vertical(), t.lateral(), t.fdof(), t.total());
    Appendf(&s, "  body      pitch %.1f deg, yaw %.1f deg, roll %.1f deg, lateral %.1f cm, vertical %.1f cm\n",
            ob.pitch_deg(), ob.yaw_deg(), ob.roll_deg(), ob.lateral_cm(), ob.vertical_cm());
    for (const auto& x : ob.fdof_excursions())
      Appendf(&s, "  excursion %-34s %6.1f %s\n", x.fdof().c_str(), x.excursion(), x.unit().c_str());
    const auto& tw = g.trackway();
    Appendf(&s, "  trackway  stride %.1f cm, pace %.1f cm, gauge %.1f cm, pace angle %.1f deg\n", tw.stride_cm(),
            tw.pace_cm(), tw.gauge_cm(), tw.pace_angle_deg());
  }
  double total = 0;
  for (const auto& st : r.stages()) total += st.seconds();
  Appendf(&s, "  total     %.3f s\n", total);
  return s;
}

}  // namespace gaga
