#include "core/organize.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <numeric>
#include <thread>

#include "absl/strings/str_cat.h"
#include "core/parallel.h"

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

using internal::ParallelFor;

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
  if (p.grid) {
    g = *p.grid;
    if (!(g.box_cm > 0) || g.nx < 1 || g.ny < 1 || g.nz < 2) {
      return absl::InvalidArgumentError("organize: the given box grid is empty");
    }
  } else {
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

  // Index (§7 search): samples are counting-sorted by (box, yaw cell) with yaw
  // cells of width w >= sqrt(3) * epsilon (stable: sample order within a key),
  // then each run is sorted by pitch. RMS < epsilon implies |dy| < w, so a
  // query visits the three yaw cells around its mirrored yaw; and since
  // RMS >= |dp| / sqrt(3), it scans each run outwards from its pitch and stops
  // on each side once |dp| / sqrt(3) exceeds the best offset so far. Entries
  // carry their angles for locality.
  const double eps = cs.tolerance_rad;
  const double inv_box = 1.0 / g.box_cm;
  auto coord = [&](int axis, double v, int count) {
    return std::clamp(static_cast<int>(std::floor((v - g.min_cm[axis]) * inv_box)), 0, count - 1);
  };
  float yaw_abs = 0;
  for (int64_t s = 0; s < n; ++s) yaw_abs = std::max(yaw_abs, std::fabs(ang[3 * s + 1]));
  double ycell = eps * std::sqrt(3.0) * (1 + 1e-6);
  int yaw_cells = static_cast<int>(std::floor(2 * yaw_abs / ycell)) + 1;
  constexpr int64_t kMaxKeys = int64_t{1} << 22;  // keeps the histograms small
  while (static_cast<int64_t>(yaw_cells) * nboxes > kMaxKeys && yaw_cells > 1) {
    ycell *= 1.5;  // coarser cells stay correct: the scan covers more than the window
    yaw_cells = static_cast<int>(std::floor(2 * yaw_abs / ycell)) + 1;
  }
  const double inv_ycell = 1.0 / ycell;
  // Yaw cells cover [-yaw_abs, yaw_abs], the mirrored range included.
  auto yaw_cell = [&](double yaw) {
    return std::clamp(static_cast<int>((yaw + yaw_abs) * inv_ycell), 0, yaw_cells - 1);
  };
  const int64_t nkeys = static_cast<int64_t>(nboxes) * yaw_cells;
  std::vector<uint32_t> key(n);
  std::atomic<bool> cancelled{false};
  // Parallel counting sort: per-thread histograms over contiguous sample
  // ranges, then offsets in (key, thread) order keep the result stable.
  const int64_t per = (n + threads - 1) / threads;
  std::vector<std::vector<uint32_t>> hist(threads);
  auto run_threads = [&](auto&& fn) {
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back([&, t] { fn(t); });
    for (auto& th : pool) th.join();
  };
  run_threads([&](int t) {
    hist[t].assign(nkeys, 0);
    const int64_t s0 = t * per, s1 = std::min(n, s0 + per);
    for (int64_t s = s0; s < s1; ++s) {
      if ((s & 0xffff) == 0 && p.control.IsCancelled()) return;
      const int box = g.Index(coord(0, pos[3 * s] + g.shift_x_cm, g.nx), coord(1, pos[3 * s + 1], g.ny),
                              coord(2, pos[3 * s + 2], g.nz));
      const uint32_t k = static_cast<uint32_t>(static_cast<int64_t>(box) * yaw_cells + yaw_cell(ang[3 * s + 1]));
      key[s] = k;
      ++hist[t][k];
    }
  });
  if (p.control.IsCancelled()) return absl::CancelledError("organize: cancelled");
  std::vector<uint32_t> key_start(nkeys + 1, 0);
  {
    uint32_t run = 0;
    for (int64_t k = 0; k < nkeys; ++k) {
      key_start[k] = run;
      for (int t = 0; t < threads; ++t) {
        const uint32_t c = hist[t][k];
        hist[t][k] = run;  // becomes this thread's write cursor for key k
        run += c;
      }
    }
    key_start[nkeys] = run;
  }
  struct Entry {
    float pitch, yaw, roll;
    uint32_t sample;
  };
  std::vector<Entry> sorted(n);
  run_threads([&](int t) {
    const int64_t s0 = t * per, s1 = std::min(n, s0 + per);
    for (int64_t s = s0; s < s1; ++s) {
      if ((s & 0xffff) == 0 && p.control.IsCancelled()) return;
      sorted[hist[t][key[s]]++] = {ang[3 * s], ang[3 * s + 1], ang[3 * s + 2], static_cast<uint32_t>(s)};
    }
  });
  hist.clear();
  std::vector<uint32_t>().swap(key);
  if (p.control.IsCancelled()) return absl::CancelledError("organize: cancelled");
  ParallelFor(threads, nkeys, 16, p.control, &cancelled, [&](int64_t k0, int64_t k1) {
    for (int64_t k = k0; k < k1; ++k) {
      std::sort(sorted.begin() + key_start[k], sorted.begin() + key_start[k + 1], [](const Entry& x, const Entry& y) {
        return x.pitch < y.pitch || (x.pitch == y.pitch && x.sample < y.sample);
      });
    }
  });
  if (cancelled) return absl::CancelledError("organize: cancelled");

  // Visual summary: smallest RMS orientation change from neutral per box.
  cs.box_min_rms_rad.assign(nboxes, std::numeric_limits<float>::quiet_NaN());
  for (int b = 0; b < nboxes; ++b) {
    const uint32_t i0 = key_start[static_cast<int64_t>(b) * yaw_cells];
    const uint32_t i1 = key_start[static_cast<int64_t>(b + 1) * yaw_cells];
    float best = std::numeric_limits<float>::infinity();
    for (uint32_t i = i0; i < i1; ++i) {
      const Entry& e = sorted[i];
      best = std::min(best, e.pitch * e.pitch + e.yaw * e.yaw + e.roll * e.roll);
    }
    if (i1 > i0) cs.box_min_rms_rad[b] = std::sqrt(best / 3.0f);
  }

  // Sibling search (§7): target box = mirrored lateral box, same vertical box,
  // swing_boxes forward; nearest mirrored orientation under epsilon wins (ties:
  // the lower sample index).
  // Queries run per source box: all its samples share one target box, so the
  // target's entries stay in cache. Found pairs are collected per source box
  // and merged in sample order afterwards (deterministic for any thread count).
  struct Found {
    uint32_t sample, sibling;
    float rms;
  };
  std::vector<std::vector<Found>> found(nboxes);
  std::atomic<int64_t> progress_done{0};
  ParallelFor(threads, nboxes, 16, p.control, &cancelled, [&](int64_t b0, int64_t b1) {
    int64_t done_here = 0;
    for (int64_t bs = b0; bs < b1; ++bs) {
      const uint32_t i0 = key_start[bs * yaw_cells], i1 = key_start[(bs + 1) * yaw_cells];
      done_here += i1 - i0;
      if (i0 == i1) continue;
      const int iy = static_cast<int>((bs / g.nx) % g.ny);
      const int iz = static_cast<int>(bs / (static_cast<int64_t>(g.nx) * g.ny)) + cs.swing_boxes;
      if (iz < 0 || iz >= g.nz) continue;
      for (uint32_t i = i0; i < i1; ++i) {
        const Entry& q = sorted[i];
        const float* pq = pos + 3 * static_cast<size_t>(q.sample);
        // The mirrored lateral box of this sample's own position (§7).
        const double xm = -(pq[0] + g.shift_x_cm);
        const int ixm = static_cast<int>(std::floor((xm - g.min_cm.x) * inv_box));
        if (ixm < 0 || ixm >= g.nx) continue;
        const int64_t b = g.Index(ixm, iy, iz);
        const float* a = &q.pitch;
        double best = eps;
        uint32_t best_s = kNoSample;
        auto consider = [&](const Entry& e) {
          const double d = MirroredRmsOffset(a, &e.pitch);
          if (d < best || (d == best && best_s != kNoSample && e.sample < best_s)) {
            best = d;
            best_s = e.sample;
          }
        };
        constexpr double kInvSqrt3 = 0.57735026918962576;
        const int yc = yaw_cell(-a[1]);
        for (int yi = std::max(0, yc - 1); yi <= std::min(yaw_cells - 1, yc + 1); ++yi) {
          const Entry* lo = sorted.data() + key_start[b * yaw_cells + yi];
          const Entry* hi = sorted.data() + key_start[b * yaw_cells + yi + 1];
          const Entry* mid = std::lower_bound(lo, hi, a[0], [](const Entry& e, float v) { return e.pitch < v; });
          // Outward scan; a side stops once |dp| / sqrt(3) > best (nothing as close beyond).
          const Entry* up = mid;
          const Entry* down = mid;
          bool up_open = up != hi, down_open = down != lo;
          while (up_open || down_open) {
            if (up_open) {
              if ((up->pitch - a[0]) * kInvSqrt3 > best) {
                up_open = false;
              } else {
                consider(*up);
                up_open = ++up != hi;
              }
            }
            if (down_open) {
              const Entry& e = *(down - 1);
              if ((a[0] - e.pitch) * kInvSqrt3 > best) {
                down_open = false;
              } else {
                consider(e);
                down_open = --down != lo;
              }
            }
          }
        }
        if (best_s != kNoSample) found[bs].push_back({q.sample, best_s, static_cast<float>(best)});
      }
    }
    const int64_t done = progress_done.fetch_add(done_here) + done_here;
    if (p.control.on_progress) p.control.on_progress(static_cast<double>(done) / static_cast<double>(n));
  });
  if (cancelled || p.control.IsCancelled()) return absl::CancelledError("organize: cancelled");
  {
    std::vector<Found> all;
    for (auto& f : found) all.insert(all.end(), f.begin(), f.end());
    std::vector<std::vector<Found>>().swap(found);
    std::sort(all.begin(), all.end(), [](const Found& x, const Found& y) { return x.sample < y.sample; });
    cs.samples.reserve(all.size());
    cs.siblings.reserve(all.size());
    cs.sibling_rms_rad.reserve(all.size());
    for (const Found& f : all) {
      cs.samples.push_back(f.sample);
      cs.siblings.push_back(f.sibling);
      cs.sibling_rms_rad.push_back(f.rms);
    }
  }
  if (cs.samples.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "organize: the constrained space is empty: no sample has a mirrored sibling ", cs.timing.swing_cm,
        " cm forward within ", cs.tolerance_rad * kRadToDeg,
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
