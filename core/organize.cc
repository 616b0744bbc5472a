#include "core/organize.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <numeric>
#include <thread>

#include "absl/strings/str_cat.h"

namespace gaga {

GaitTiming GaitTiming::Make(double duty_factor, double step_length_cm) {
  GaitTiming t;
  t.duty_factor = duty_factor;
  t.step_length_cm = step_length_cm;
  t.stride_cm = step_length_cm / duty_factor;
  t.dual_support_cm = step_length_cm - t.stride_cm / 2;
  t.swing_cm = step_length_cm - t.dual_support_cm;
  return t;
}

int BoxGrid::Coord(int axis, double v) const {
  const int n = axis == 0 ? nx : (axis == 1 ? ny : nz);
  const int c = static_cast<int>(std::floor((v - min_cm[axis]) / box_cm));
  return std::clamp(c, 0, n - 1);
}

int64_t ConstrainedSpace::MaxSliceCount() const {
  int64_t best = 0;
  for (size_t i = 0; i + 1 < slice_start.size(); ++i) best = std::max<int64_t>(best, slice_start[i + 1] - slice_start[i]);
  return best;
}

int ConstrainedSpace::SliceOf(const LimbSpace& space, uint32_t sample) const {
  return grid.Coord(2, space.positions_cm[3 * static_cast<size_t>(sample) + 2]);
}

double MirroredRmsOffset(const float* a, const float* b) {
  const double dp = a[0] - b[0], dy = a[1] + b[1], dr = a[2] + b[2];
  return std::sqrt((dp * dp + dy * dy + dr * dr) / 3.0);
}

namespace {

template <typename Fn>
void ParallelFor(int threads, int64_t n, int64_t chunk, const StageControl& control, std::atomic<bool>* cancelled,
                 Fn&& fn) {
  std::atomic<int64_t> next{0};
  auto worker = [&]() {
    while (true) {
      const int64_t begin = next.fetch_add(chunk);
      if (begin >= n || cancelled->load(std::memory_order_relaxed)) return;
      if (control.IsCancelled()) {
        *cancelled = true;
        return;
      }
      fn(begin, std::min(n, begin + chunk));
    }
  };
  if (threads <= 1) {
    worker();
    return;
  }
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
}

}  // namespace

absl::Status OrganizeSpace(const LimbSpace& space, const OrganizeParams& p, ConstrainedSpace* out) {
  if (!(p.duty_factor > 0.5 && p.duty_factor < 1.0)) {
    return absl::InvalidArgumentError("organize.duty_factor: must be in (0.5, 1) for a walk");
  }
  if (!(p.tolerance_deg > 0 && p.tolerance_deg <= 45)) {
    return absl::InvalidArgumentError("organize.tolerance_deg: must be in (0, 45]");
  }
  if (!(p.step_length_cm > 0) || !std::isfinite(p.step_length_cm)) {
    return absl::InvalidArgumentError("organize.step_length: must be > 0");
  }
  if (p.box_count < 2 || p.box_count > 1000) {
    return absl::InvalidArgumentError("organize.box_count: must be in [2, 1000]");
  }
  const int64_t n = space.size();
  if (n == 0 || n >= static_cast<int64_t>(kNoSample)) {
    return absl::InvalidArgumentError("organize: the explored space is empty or too large");
  }
  const int threads = std::max(1, p.threads > 0 ? p.threads : static_cast<int>(std::thread::hardware_concurrency()));
  const float* pos = space.positions_cm.data();
  const float* ang = space.angles_rad.data();

  ConstrainedSpace& cs = *out;
  cs = ConstrainedSpace{};
  cs.explored_count = n;
  cs.timing = GaitTiming::Make(p.duty_factor, p.step_length_cm);
  cs.tolerance_rad = p.tolerance_deg * kDegToRad;

  // Lateral shift for the requested step width. The neutral sample's x is the
  // root over the neutral foot print; the neutral print sits at -x_offset.
  BoxGrid& g = cs.grid;
  {
    const Aabb box = BoundingBox(space);
    double shift = 0;
    if (p.step_width_cm >= 0) {
      // Foot print at x_F = root_x(neutral) - foot offset. With the root at x = 0
      // at neutral and the print of a right limb at x_F0 <= 0, a step width w puts
      // the print at -w/2: every root position moves by (-w/2 - x_F0).
      shift = -p.step_width_cm / 2 - space.neutral_foot_x_cm;
    }
    g.shift_x_cm = shift;
    g.min_cm = {box.min.x + shift, box.min.y, box.min.z};
    g.max_cm = {box.max.x + shift, box.max.y, box.max.z};
    const double extent_z = box.max.z - box.min.z;
    if (!(extent_z > 0)) {
      return absl::FailedPreconditionError("organize: the explored space has no extent along the travel axis");
    }
    g.box_cm = extent_z / p.box_count;
    g.nz = p.box_count;
    g.nx = std::max(1, static_cast<int>(std::ceil((g.max_cm.x - g.min_cm.x) / g.box_cm)));
    g.ny = std::max(1, static_cast<int>(std::ceil((g.max_cm.y - g.min_cm.y) / g.box_cm)));
  }
  cs.swing_boxes = static_cast<int>(std::lround(cs.timing.swing_cm / g.box_cm));
  cs.dual_support_slices = static_cast<int>(std::lround(cs.timing.dual_support_cm / g.box_cm));
  const int nboxes = g.BoxCount();

  // Box of every sample, then a counting sort into per-box runs (CSR).
  std::vector<uint32_t> box_of(n);
  for (int64_t s = 0; s < n; ++s) {
    const int ix = g.Coord(0, pos[3 * s] + g.shift_x_cm);
    const int iy = g.Coord(1, pos[3 * s + 1]);
    const int iz = g.Coord(2, pos[3 * s + 2]);
    box_of[s] = static_cast<uint32_t>(g.Index(ix, iy, iz));
  }
  std::vector<uint32_t> box_start(nboxes + 1, 0);
  for (int64_t s = 0; s < n; ++s) ++box_start[box_of[s] + 1];
  std::partial_sum(box_start.begin(), box_start.end(), box_start.begin());
  std::vector<uint32_t> by_box(n);
  {
    std::vector<uint32_t> fill(box_start.begin(), box_start.end() - 1);
    for (int64_t s = 0; s < n; ++s) by_box[fill[box_of[s]]++] = static_cast<uint32_t>(s);
  }
  // Index each box by pitch: sort its run by (pitch, sample) so a query scans a
  // pitch window only. Keys are copied beside the indices for cache locality.
  std::vector<float> pitch_sorted(n);
  std::atomic<bool> cancelled{false};
  ParallelFor(threads, nboxes, 64, p.control, &cancelled, [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b) {
      auto first = by_box.begin() + box_start[b], last = by_box.begin() + box_start[b + 1];
      std::sort(first, last, [&](uint32_t a, uint32_t c) {
        return ang[3 * a] < ang[3 * c] || (ang[3 * a] == ang[3 * c] && a < c);
      });
      for (uint32_t i = box_start[b]; i < box_start[b + 1]; ++i) pitch_sorted[i] = ang[3 * by_box[i]];
    }
  });
  if (cancelled) return absl::CancelledError("organize: cancelled");

  // Visual summary: smallest RMS orientation change from neutral per box.
  cs.box_min_rms_rad.assign(nboxes, std::numeric_limits<float>::quiet_NaN());
  for (int b = 0; b < nboxes; ++b) {
    float best = std::numeric_limits<float>::infinity();
    for (uint32_t i = box_start[b]; i < box_start[b + 1]; ++i) {
      const float* a = ang + 3 * static_cast<size_t>(by_box[i]);
      best = std::min(best, std::sqrt((a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) / 3.0f));
    }
    if (box_start[b + 1] > box_start[b]) cs.box_min_rms_rad[b] = best;
  }

  // Sibling search (§7): target box = mirrored lateral box, same vertical box,
  // swing_boxes forward; nearest mirrored orientation under epsilon wins.
  const double eps = cs.tolerance_rad;
  const float window = static_cast<float>(eps * std::sqrt(3.0));  // |dp| <= sqrt(3) * RMS
  std::vector<uint32_t> sibling(n, kNoSample);
  std::vector<float> sibling_rms(n, 0.0f);
  std::atomic<int64_t> progress_done{0};
  ParallelFor(threads, n, 1 << 15, p.control, &cancelled, [&](int64_t s0, int64_t s1) {
    for (int64_t s = s0; s < s1; ++s) {
      const double xm = -(pos[3 * s] + g.shift_x_cm);  // mirrored across x = 0
      const int ixm = static_cast<int>(std::floor((xm - g.min_cm.x) / g.box_cm));
      if (ixm < 0 || ixm >= g.nx) continue;
      const int iy = g.Coord(1, pos[3 * s + 1]);
      const int iz = g.Coord(2, pos[3 * s + 2]) + cs.swing_boxes;
      if (iz < 0 || iz >= g.nz) continue;
      const int b = g.Index(ixm, iy, iz);
      const float* a = ang + 3 * s;
      const float* lo = pitch_sorted.data() + box_start[b];
      const float* hi = pitch_sorted.data() + box_start[b + 1];
      const float* it = std::lower_bound(lo, hi, a[0] - window);
      double best = eps;
      uint32_t best_s = kNoSample;
      for (; it != hi && *it <= a[0] + window; ++it) {
        const uint32_t t = by_box[box_start[b] + (it - lo)];
        const double d = MirroredRmsOffset(a, ang + 3 * static_cast<size_t>(t));
        if (d < best || (d == best && best_s != kNoSample && t < best_s)) {
          best = d;
          best_s = t;
        }
      }
      sibling[s] = best_s;
      sibling_rms[s] = static_cast<float>(best);
    }
    const int64_t done = progress_done.fetch_add(s1 - s0) + (s1 - s0);
    if (p.control.on_progress) p.control.on_progress(static_cast<double>(done) / static_cast<double>(n));
  });
  if (cancelled) return absl::CancelledError("organize: cancelled");

  for (int64_t s = 0; s < n; ++s) {
    if (sibling[s] == kNoSample) continue;
    cs.samples.push_back(static_cast<uint32_t>(s));
    cs.siblings.push_back(sibling[s]);
    cs.sibling_rms_rad.push_back(sibling_rms[s]);
  }
  if (cs.samples.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "organize: the constrained space is empty: no sample has a mirrored sibling ", cs.timing.swing_cm,
        " cm forward within ", p.tolerance_deg,
        " deg; shorten organize.step_length, raise organize.tolerance_deg or lower organize.duty_factor"));
  }
  // Back data: at least L behind the front of the space.
  const double back_limit = g.max_cm.z - cs.timing.step_length_cm;
  for (size_t i = 0; i < cs.samples.size(); ++i) {
    if (pos[3 * static_cast<size_t>(cs.samples[i]) + 2] <= back_limit) cs.back.push_back(static_cast<uint32_t>(i));
  }
  if (cs.back.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "organize: no constrained sample lies a step length (", cs.timing.step_length_cm,
        " cm) behind the front of the space; shorten organize.step_length"));
  }
  // Slice data: group by forward box.
  cs.slice_start.assign(g.nz + 1, 0);
  std::vector<int> slice_of(cs.samples.size());
  for (size_t i = 0; i < cs.samples.size(); ++i) {
    slice_of[i] = g.Coord(2, pos[3 * static_cast<size_t>(cs.samples[i]) + 2]);
    ++cs.slice_start[slice_of[i] + 1];
  }
  std::partial_sum(cs.slice_start.begin(), cs.slice_start.end(), cs.slice_start.begin());
  cs.slice_items.resize(cs.samples.size());
  {
    std::vector<uint32_t> fill(cs.slice_start.begin(), cs.slice_start.end() - 1);
    for (size_t i = 0; i < cs.samples.size(); ++i) cs.slice_items[fill[slice_of[i]]++] = static_cast<uint32_t>(i);
  }
  // Some RD in the back data must have a non-empty RLU slice.
  bool any_pair = false;
  for (uint32_t bi : cs.back) {
    const int z = slice_of[bi] + cs.dual_support_slices;
    if (z < g.nz && cs.slice_start[z + 1] > cs.slice_start[z]) {
      any_pair = true;
      break;
    }
  }
  if (!any_pair) {
    return absl::FailedPreconditionError(
        "organize: no RD sample has a constrained RLU sample a dual-support length ahead; change "
        "organize.duty_factor or organize.step_length");
  }
  if (p.control.on_progress) p.control.on_progress(1.0);
  return absl::OkStatus();
}

}  // namespace gaga
