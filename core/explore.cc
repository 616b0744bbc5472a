#include "core/explore.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <thread>

#include "absl/strings/str_cat.h"

namespace gaga {

void FdofGrid::Decode(int64_t sample, std::span<double> out) const {
  for (int i = 0; i < FdofCount(); ++i) out[i] = Value(i, sample);
}

namespace {

double Norm3(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

// ceil(x / r) with a small guard so that 20 / 5 counts 4, not 5. Saturates at
// kStepsCap (also for an infinite quotient), so that na + nb + 1 cannot
// overflow whatever the resolution.
constexpr int64_t kStepsCap = kSampleCountCap / 4;
int64_t StepsFor(double x, double r) {
  if (x <= 0) return 0;
  const double q = std::ceil(x / r - 1e-9);
  if (!(q < static_cast<double>(kStepsCap))) return kStepsCap;
  return q < 0 ? 0 : static_cast<int64_t>(q);
}

// The kDissertation count n = max(1, floor(range / r)), saturated like StepsFor.
int64_t DissertationCount(double range, double r) {
  const double q = std::floor(range / r + 1e-9);
  if (!(q < static_cast<double>(kStepsCap))) return kStepsCap;
  return std::max<int64_t>(1, static_cast<int64_t>(q));
}

double Resolution(const FdofExcursion& e, const SamplingParams& params) {
  return e.translational ? params.translational_resolution_cm : params.angular_resolution_deg;
}

}  // namespace

FdofExcursion ComputeExcursion(const Fdof& f) {
  const bool rotation_static = f.min.r_deg == f.neutral.r_deg && f.max.r_deg == f.neutral.r_deg;
  if (rotation_static) {
    return {Norm3(f.min.t_cm, f.neutral.t_cm), Norm3(f.max.t_cm, f.neutral.t_cm), true};
  }
  return {Norm3(f.min.r_deg, f.neutral.r_deg), Norm3(f.max.r_deg, f.neutral.r_deg), false};
}

int64_t FdofSampleCount(const Fdof& fdof, const SamplingParams& params) {
  const FdofExcursion e = ComputeExcursion(fdof);
  const double r = Resolution(e, params);
  if (params.rule == SamplingRule::kDissertation) {
    const double range = e.translational ? Norm3(fdof.max.t_cm, fdof.min.t_cm) : Norm3(fdof.max.r_deg, fdof.min.r_deg);
    const int64_t n = DissertationCount(range, r);
    return n >= kStepsCap ? kSampleCountCap : n;
  }
  const int64_t na = StepsFor(e.below, r), nb = StepsFor(e.above, r);
  return na >= kStepsCap || nb >= kStepsCap ? kSampleCountCap : na + nb + 1;
}

int64_t SaturatingProduct(std::span<const int64_t> counts) {
  int64_t total = 1;
  for (int64_t c : counts) {
    if (c <= 0) return 0;
    total = total > kSampleCountCap / c ? kSampleCountCap : std::min(kSampleCountCap, total * c);
  }
  return total;
}

std::vector<double> SampleFdof(const Fdof& fdof, const SamplingParams& params) {
  if (FdofSampleCount(fdof, params) > kMaxLimbSamples) return {};
  const FdofExcursion e = ComputeExcursion(fdof);
  const double r = Resolution(e, params);
  std::vector<double> v;
  if (params.rule == SamplingRule::kDissertation) {
    // n = floor(|max - min| / r) values over [-1, 1], |max - min| on the same
    // component group (rotation or translation) as the excursions.
    const double range = e.translational ? Norm3(fdof.max.t_cm, fdof.min.t_cm) : Norm3(fdof.max.r_deg, fdof.min.r_deg);
    const int64_t n = DissertationCount(range, r);
    if (n == 1) return {0.0};
    v.reserve(static_cast<size_t>(n));
    for (int64_t j = 0; j < n; ++j) v.push_back(-1.0 + 2.0 * static_cast<double>(j) / static_cast<double>(n - 1));
    return v;
  }
  const int64_t na = StepsFor(e.below, r), nb = StepsFor(e.above, r);
  v.reserve(static_cast<size_t>(na + nb + 1));
  for (int64_t j = 0; j < na; ++j) v.push_back(-1.0 + static_cast<double>(j) / static_cast<double>(na));
  v.push_back(0.0);
  for (int64_t j = 1; j <= nb; ++j) v.push_back(static_cast<double>(j) / static_cast<double>(nb));
  return v;
}

absl::StatusOr<FdofGrid> MakeFdofGrid(std::vector<std::vector<double>> values, std::string_view field) {
  FdofGrid g;
  g.total = 1;
  for (size_t i = 0; i < values.size(); ++i) {
    if (values[i].empty()) {
      return absl::InvalidArgumentError(absl::StrCat(std::string(field), ": FDOF ", i, " has no sample values"));
    }
    g.strides.push_back(g.total);
    if (g.total > kMaxLimbSamples / static_cast<int64_t>(values[i].size())) {
      return absl::ResourceExhaustedError(absl::StrCat(
          std::string(field), ": the exploration would exceed ", kMaxLimbSamples,
          " samples; use a coarser resolution or hold some FDOFs at neutral"));
    }
    g.total *= static_cast<int64_t>(values[i].size());
  }
  g.values = std::move(values);
  g.translational.assign(g.values.size(), false);
  return g;
}

absl::StatusOr<FdofGrid> BuildFdofGrid(const Limb& limb, const SamplingParams& params) {
  if (!(params.angular_resolution_deg > 0) || !std::isfinite(params.angular_resolution_deg)) {
    return absl::InvalidArgumentError("explore.angular_resolution_deg: must be > 0");
  }
  if (!(params.translational_resolution_cm > 0) || !std::isfinite(params.translational_resolution_cm)) {
    return absl::InvalidArgumentError("explore.translational_resolution_cm: must be > 0");
  }
  // Counted first (saturating), so that no value list is built for a grid
  // that cannot be explored.
  std::vector<int64_t> counts;
  for (const Joint& j : limb.joints)
    for (const Fdof& f : j.fdofs) counts.push_back(FdofSampleCount(f, params));
  if (const int64_t total = SaturatingProduct(counts); total > kMaxLimbSamples) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "explore.angular_resolution_deg: the exploration would have ", total >= kSampleCountCap ? "over " : "",
        static_cast<double>(total), " samples, more than ", kMaxLimbSamples,
        "; use a coarser resolution or hold some FDOFs at neutral"));
  }
  std::vector<std::vector<double>> values;
  std::vector<bool> translational;
  for (const Joint& j : limb.joints) {
    for (const Fdof& f : j.fdofs) {
      values.push_back(SampleFdof(f, params));
      translational.push_back(ComputeExcursion(f).translational);
    }
  }
  absl::StatusOr<FdofGrid> g = MakeFdofGrid(std::move(values), "explore.angular_resolution_deg");
  if (g.ok()) g->translational = std::move(translational);
  return g;
}

namespace {

// Per-joint table of inverse joint transforms over all combinations of that
// joint's FDOF samples; combination index = sum digit_f * local_stride_f.
struct JointTable {
  std::vector<Transform> inverse;  // X_JP for every combination
  int first_fdof = 0;              // index of the joint's first FDOF in the grid
  int fdof_count = 0;
  int64_t grid_stride = 1;         // grid stride of the joint's first FDOF
};

// Combinations between two cancel polls in the table and resize loops.
constexpr int64_t kPollEvery = 4096;

// Returns false (tables incomplete) when control is cancelled meanwhile.
bool BuildTables(const Limb& limb, const FdofGrid& grid, const Mat3& R_WR0_T, const StageControl& control,
                 std::vector<JointTable>* out) {
  std::vector<JointTable>& tables = *out;
  int fdof = 0;
  std::vector<double> vals;
  for (size_t ji = 0; ji < limb.joints.size(); ++ji) {
    const Joint& joint = limb.joints[ji];
    JointTable t;
    t.first_fdof = fdof;
    t.fdof_count = static_cast<int>(joint.fdofs.size());
    t.grid_stride = t.fdof_count > 0 ? grid.strides[fdof] : 1;
    int64_t combos = 1;
    for (int f = 0; f < t.fdof_count; ++f) combos *= grid.Count(fdof + f);
    t.inverse.reserve(static_cast<size_t>(combos));  // pages are touched as entries are written, between polls
    vals.assign(t.fdof_count, 0.0);
    for (int64_t c = 0; c < combos; ++c) {
      if (c % kPollEvery == kPollEvery - 1 && control.IsCancelled()) return false;
      int64_t rem = c;
      for (int f = 0; f < t.fdof_count; ++f) {
        const int n = grid.Count(fdof + f);
        vals[f] = grid.values[fdof + f][rem % n];
        rem /= n;
      }
      Transform inv = JointTransform(joint, vals).Inverse();
      // Fold R_WR0^T into the innermost (first) joint so that the product's
      // rotation is directly R_rel = R_WR * R_WR0^T; its translation is unchanged.
      if (ji == 0) inv.R = inv.R * R_WR0_T;
      t.inverse.push_back(inv);
    }
    fdof += t.fdof_count;
    tables.push_back(std::move(t));
  }
  return true;
}

// Sizes v to n zeroed floats in steps (the pages are touched as it grows),
// polling control between steps. Returns false when cancelled.
bool ResizePolling(std::vector<float>* v, size_t n, const StageControl& control) {
  constexpr size_t kStep = size_t{16} << 20;  // floats: 64 MiB, a few tens of ms to fault in
  v->clear();
  v->reserve(n);
  while (v->size() < n) {
    if (control.IsCancelled()) return false;
    v->resize(std::min(n, v->size() + kStep));
  }
  return true;
}

}  // namespace

absl::Status ExploreLimb(const Limb& limb, const NeutralPlacement& neutral, FdofGrid grid,
                         const ExploreOptions& options, LimbSpace* space) {
  if (grid.FdofCount() != limb.FdofCount()) {
    return absl::InvalidArgumentError("explore: the FDOF grid does not belong to this limb");
  }
  if (limb.joints.size() > static_cast<size_t>(kMaxLimbJoints)) {
    return absl::InvalidArgumentError(
        absl::StrCat("explore: limbs with more than ", kMaxLimbJoints, " joints are not supported"));
  }
  const absl::Status cancelled_status = absl::CancelledError("explore: cancelled");
  std::vector<JointTable> tables;
  if (!BuildTables(limb, grid, neutral.X_WR0.R.Transposed(), options.control, &tables)) return cancelled_status;
  const int k = static_cast<int>(tables.size());
  const int64_t n = grid.total;
  const int64_t inner = static_cast<int64_t>(tables[0].inverse.size());
  const int64_t outer = n / inner;

  space->grid = std::move(grid);
  space->hip_height_cm = neutral.hip_height_cm;
  space->neutral_foot_x_cm = neutral.X_WE0.p.x;
  if (!ResizePolling(&space->positions_cm, static_cast<size_t>(3 * n), options.control) ||
      !ResizePolling(&space->angles_rad, static_cast<size_t>(3 * n), options.control)) {
    return cancelled_status;
  }
  float* const pos = space->positions_cm.data();
  float* const ang = space->angles_rad.data();

  int threads = options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::max(1, threads);
  // Work is handed out in blocks of outer indices; each block restarts the
  // odometer, and every prefix level is always computed by the same expression,
  // so the output does not depend on the block a sample falls in.
  const int64_t block = std::max<int64_t>(1, std::min<int64_t>(outer, (1 << 16) / std::max<int64_t>(1, inner) + 1));
  const int64_t blocks = (outer + block - 1) / block;
  std::atomic<int64_t> next_block{0};
  std::atomic<int64_t> done_blocks{0};
  std::atomic<bool> cancelled{false};

  auto worker = [&]() {
    // levels[j] = F * Jinv_{k-1} * ... * Jinv_j (levels[k] = F); digits[j] per joint.
    std::vector<Transform> levels(k + 1);
    std::vector<int64_t> digit(k, -1);
    levels[k] = neutral.X_WE0;
    while (true) {
      const int64_t b = next_block.fetch_add(1);
      if (b >= blocks || cancelled.load(std::memory_order_relaxed)) break;
      if (options.control.IsCancelled()) {
        cancelled = true;
        break;
      }
      std::fill(digit.begin(), digit.end(), -1);
      const int64_t o_end = std::min(outer, (b + 1) * block);
      for (int64_t o = b * block; o < o_end; ++o) {
        // Odometer: update levels from the outermost changed joint inwards.
        int64_t rem = o;
        std::array<int64_t, kMaxLimbJoints> want{};
        for (int j = 1; j < k; ++j) {
          const int64_t size = static_cast<int64_t>(tables[j].inverse.size());
          want[j] = rem % size;
          rem /= size;
        }
        int top = 0;
        for (int j = k - 1; j >= 1; --j) {
          if (digit[j] != want[j]) {
            top = j;
            break;
          }
        }
        for (int j = top; j >= 1; --j) {
          digit[j] = want[j];
          levels[j] = levels[j + 1] * tables[j].inverse[want[j]];
        }
        const Transform& L = levels[1];
        const Transform* T0 = tables[0].inverse.data();
        const int64_t base = o * inner;
        for (int64_t i = 0; i < inner; ++i) {
          // A block is one outer index when the innermost joint's table
          // exceeds 2^16 combinations: the flag is polled within it too.
          if ((i & 0xffff) == 0xffff && options.control.IsCancelled()) {
            cancelled = true;
            return;
          }
          const Transform& T = T0[i];
          // Only the entries the Euler decomposition reads: column 0 and row 2.
          const double r00 = L.R(0, 0) * T.R(0, 0) + L.R(0, 1) * T.R(1, 0) + L.R(0, 2) * T.R(2, 0);
          const double r10 = L.R(1, 0) * T.R(0, 0) + L.R(1, 1) * T.R(1, 0) + L.R(1, 2) * T.R(2, 0);
          const double r20 = L.R(2, 0) * T.R(0, 0) + L.R(2, 1) * T.R(1, 0) + L.R(2, 2) * T.R(2, 0);
          const double r21 = L.R(2, 0) * T.R(0, 1) + L.R(2, 1) * T.R(1, 1) + L.R(2, 2) * T.R(2, 1);
          const double r22 = L.R(2, 0) * T.R(0, 2) + L.R(2, 1) * T.R(1, 2) + L.R(2, 2) * T.R(2, 2);
          const Vec3 p = L.R * T.p + L.p;
          const int64_t s = 3 * (base + i);
          pos[s] = static_cast<float>(p.x);
          pos[s + 1] = static_cast<float>(p.y);
          pos[s + 2] = static_cast<float>(p.z);
          ang[s] = static_cast<float>(FastAtan2(r21, r22));
          ang[s + 1] = static_cast<float>(FastAtan2(-r20, std::sqrt(r00 * r00 + r10 * r10)));
          ang[s + 2] = static_cast<float>(FastAtan2(r10, r00));
        }
      }
      const int64_t d = done_blocks.fetch_add(1) + 1;
      if (options.control.on_progress && (d % 16 == 0 || d == blocks)) {
        options.control.on_progress(static_cast<double>(d) / static_cast<double>(blocks));
      }
    }
  };
  if (threads == 1) {
    worker();
  } else {
    std::vector<std::thread> pool;
    pool.reserve(threads);
    for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
    for (std::thread& t : pool) t.join();
  }
  if (cancelled) return cancelled_status;
  return absl::OkStatus();
}

Aabb BoundingBox(const LimbSpace& space) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  Aabb box{{kInf, kInf, kInf}, {-kInf, -kInf, -kInf}};
  const float* p = space.positions_cm.data();
  for (int64_t i = 0; i < space.size(); ++i) {
    for (int a = 0; a < 3; ++a) {
      box.min[a] = std::min<double>(box.min[a], p[3 * i + a]);
      box.max[a] = std::max<double>(box.max[a], p[3 * i + a]);
    }
  }
  return box;
}

}  // namespace gaga
