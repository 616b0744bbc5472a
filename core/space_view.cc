#include "core/space_view.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "core/math.h"

namespace gaga {
namespace {

uint64_t Mix(uint64_t x) {  // splitmix64 finaliser
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// `take` of `candidates` (explored indices < 2^28), uniformly by hash rank,
// appended to *out.
void Pick(const std::vector<uint32_t>& candidates, int64_t take, std::vector<uint32_t>* out) {
  if (take >= static_cast<int64_t>(candidates.size())) {
    out->insert(out->end(), candidates.begin(), candidates.end());
    return;
  }
  if (take <= 0) return;
  // Key: hash in the high bits, the index in the low 28 (unique, so the rank is total).
  constexpr uint64_t kIndexMask = (uint64_t{1} << 28) - 1;
  std::vector<uint64_t> keys(candidates.size());
  for (size_t i = 0; i < candidates.size(); ++i) keys[i] = (Mix(candidates[i]) & ~kIndexMask) | candidates[i];
  std::nth_element(keys.begin(), keys.begin() + take, keys.end());
  for (int64_t i = 0; i < take; ++i) out->push_back(static_cast<uint32_t>(keys[i] & kIndexMask));
}

double RmsDeg(const float* a) {
  return std::sqrt((double{a[0]} * a[0] + double{a[1]} * a[1] + double{a[2]} * a[2]) / 3.0) * kRadToDeg;
}

}  // namespace

absl::StatusOr<SpaceView> MakeSpaceView(const LimbSpace& space, const ConstrainedSpace* cs, int64_t limit) {
  if (limit < 1 || limit > kMaxSpaceViewLimit) {
    return absl::InvalidArgumentError(absl::StrCat("limit: must be in [1, ", kMaxSpaceViewLimit, "], got ", limit));
  }
  const int64_t n = space.size();
  if (n > int64_t{1} << 28) return absl::InvalidArgumentError("space: more than 2^28 samples");
  if (cs && cs->explored_count != n) {
    return absl::FailedPreconditionError(absl::StrCat("the constrained space was organized from ", cs->explored_count,
                                                      " samples, not this space's ", n));
  }
  SpaceView v;
  v.explored_count = n;
  v.has_constrained = cs != nullptr;
  std::vector<uint8_t> kept(static_cast<size_t>(n), 0);
  if (cs) {
    for (const uint32_t s : cs->samples) {
      if (s >= n) return absl::FailedPreconditionError("constrained sample index out of range");
      kept[s] = 1;
    }
    v.constrained_count = cs->ConstrainedCount();
  }

  // Per-box counts and minima over every sample (same binning as organize).
  std::vector<int32_t> box_of_box;  // grid box index -> index into v.boxes
  std::vector<int32_t> sample_box;  // explored sample -> grid box index
  if (cs) {
    const BoxGrid& g = cs->grid;
    v.grid = g;
    if (static_cast<int64_t>(cs->box_min_rms_rad.size()) != g.BoxCount()) {
      return absl::FailedPreconditionError("constrained space without per-box summaries");
    }
    const double inv_box = 1.0 / g.box_cm;
    auto coord = [&](int axis, double x, int count) {
      return std::clamp(static_cast<int>(std::floor((x - g.min_cm[axis]) * inv_box)), 0, count - 1);
    };
    std::vector<SpaceViewBox> all(static_cast<size_t>(g.BoxCount()));
    std::vector<double> kept_min(all.size(), std::numeric_limits<double>::infinity());
    sample_box.resize(static_cast<size_t>(n));
    for (int64_t s = 0; s < n; ++s) {
      const float* p = &space.positions_cm[3 * s];
      const int ix = coord(0, p[0] + g.shift_x_cm, g.nx), iy = coord(1, p[1], g.ny), iz = coord(2, p[2], g.nz);
      const int b = g.Index(ix, iy, iz);
      sample_box[s] = b;
      SpaceViewBox& x = all[b];
      x.ix = ix, x.iy = iy, x.iz = iz;
      ++x.explored_count;
      if (kept[s]) {
        ++x.kept_count;
        kept_min[b] = std::min(kept_min[b], RmsDeg(&space.angles_rad[3 * s]));
      }
    }
    box_of_box.assign(all.size(), -1);
    for (size_t b = 0; b < all.size(); ++b) {
      if (all[b].explored_count == 0) continue;
      all[b].min_rms_deg = double{cs->box_min_rms_rad[b]} * kRadToDeg;
      all[b].kept_min_rms_deg = all[b].kept_count ? kept_min[b] : 0.0;
      box_of_box[b] = static_cast<int32_t>(v.boxes.size());
      v.boxes.push_back(all[b]);
    }
  }

  // The budget: everything if it fits, else kept samples get at least half.
  std::vector<uint32_t> kept_list, pruned_list;
  kept_list.reserve(static_cast<size_t>(v.constrained_count));
  pruned_list.reserve(static_cast<size_t>(n - v.constrained_count));
  for (int64_t s = 0; s < n; ++s) (kept[s] ? kept_list : pruned_list).push_back(static_cast<uint32_t>(s));
  const int64_t m = static_cast<int64_t>(kept_list.size()), p = static_cast<int64_t>(pruned_list.size());
  int64_t kept_take = m, pruned_take = p;
  if (m + p > limit) {
    kept_take = std::min(m, std::max(limit / 2, limit - p));
    pruned_take = std::min(p, limit - kept_take);
  }
  Pick(kept_list, kept_take, &v.samples);
  Pick(pruned_list, pruned_take, &v.samples);
  std::sort(v.samples.begin(), v.samples.end());
  v.kept_shown = kept_take;
  v.pruned_shown = pruned_take;

  const size_t k = v.samples.size();
  v.positions_cm.resize(3 * k);
  v.angles_deg.resize(3 * k);
  v.kept.resize(k);
  v.box.resize(k);
  const float shift = cs ? static_cast<float>(cs->grid.shift_x_cm) : 0.0f;
  for (size_t i = 0; i < k; ++i) {
    const uint32_t s = v.samples[i];
    for (int a = 0; a < 3; ++a) {
      v.positions_cm[3 * i + a] = space.positions_cm[3 * size_t{s} + a] + (a == 0 ? shift : 0.0f);
      v.angles_deg[3 * i + a] = static_cast<float>(space.angles_rad[3 * size_t{s} + a] * kRadToDeg);
    }
    v.kept[i] = kept[s];
    v.box[i] = cs ? box_of_box[sample_box[s]] : -1;
  }
  return v;
}

}  // namespace gaga
