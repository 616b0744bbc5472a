#include "core/organize.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstring>
#include <new>
#include <numeric>
#include <optional>
#include <thread>

#if defined(__linux__)
#include <sys/mman.h>
#endif
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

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

namespace {

constexpr uintptr_t kHugePage = uintptr_t{2} << 20;

// Asks the kernel to back [p, p + bytes) with transparent huge pages (only
// the 2 MiB-aligned interior can be) and to map all of it now, in one call.
// A page fault costs about 15 us on this project's VMs (a trap per 4 KiB
// page), so first-touching the stage's few hundred MB of new memory page by
// page costs more than the stage's own work; populating in the kernel is
// about 14x cheaper, and huge pages cut the count 512-fold. Best effort: a
// no-op where unsupported (MADV_POPULATE_WRITE needs Linux 5.14).
void PrepareMemory(void* p, size_t bytes) {
#if defined(__linux__)
  if (bytes == 0) return;
  const uintptr_t a = reinterpret_cast<uintptr_t>(p);
#if defined(MADV_HUGEPAGE)
  const uintptr_t huge_begin = (a + kHugePage - 1) & ~(kHugePage - 1);
  const uintptr_t huge_end = (a + bytes) & ~(kHugePage - 1);
  if (huge_end > huge_begin) madvise(reinterpret_cast<void*>(huge_begin), huge_end - huge_begin, MADV_HUGEPAGE);
#endif
  constexpr int kPopulateWrite = 23;  // MADV_POPULATE_WRITE, absent from older headers
  constexpr uintptr_t kPage = 4096;
  const uintptr_t begin = a & ~(kPage - 1), end = (a + bytes + kPage - 1) & ~(kPage - 1);
  if (bytes >= 16 * kPage) madvise(reinterpret_cast<void*>(begin), end - begin, kPopulateWrite);
#else
  (void)p;
  (void)bytes;
#endif
}

// An uninitialised array of trivially copyable T for the stage's scratch,
// 2 MiB-aligned and advised for huge pages on Linux. Not copyable.
template <typename T>
class ScratchArray {
 public:
  explicit ScratchArray(size_t n) : n_(n) {
    if (n == 0) return;
    bytes_ = (n * sizeof(T) + kHugePage - 1) & ~(kHugePage - 1);
#if defined(__linux__)
    void* m = mmap(nullptr, bytes_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (m != MAP_FAILED) {
      mapped_ = true;
      PrepareMemory(m, bytes_);
      data_ = static_cast<T*>(m);
      return;
    }
#endif
    data_ = static_cast<T*>(::operator new(bytes_, std::align_val_t{alignof(T)}));
  }
  ~ScratchArray() {
    if (!data_) return;
#if defined(__linux__)
    if (mapped_) {
      munmap(data_, bytes_);
      return;
    }
#endif
    ::operator delete(data_, std::align_val_t{alignof(T)});
  }
  ScratchArray(const ScratchArray&) = delete;
  ScratchArray& operator=(const ScratchArray&) = delete;
  T* data() { return data_; }
  T& operator[](size_t i) { return data_[i]; }
  size_t size() const { return n_; }

 private:
  T* data_ = nullptr;
  size_t n_ = 0, bytes_ = 0;
  bool mapped_ = false;
};

// Sizes a std::vector to n copies of value, its buffer prepared first.
template <typename T>
void AssignPrepared(std::vector<T>& v, size_t n, T value = T{}) {
  v.clear();
  v.reserve(n);
  PrepareMemory(v.data(), n * sizeof(T));
  v.assign(n, value);
}

// A sample's angles and index: one 16-byte record of the box-ordered arrays.
struct Entry {
  float pitch, yaw, roll;
  uint32_t sample;
};
// A found pair, written over a query slot once the box's queries are copied
// out; `slice` is the sample's forward box, with kBack set when it is in the
// back data.
struct Found {
  uint32_t sample, sibling;
  float rms;
  uint32_t slice;
};
constexpr uint32_t kBack = uint32_t{1} << 31;
static_assert(sizeof(Entry) == sizeof(Found));

// One axis of a target box's orientation grid: cells of width c from lo.
struct CellAxis {
  double lo = 0, c = 1, inv_c = 1;
  int n = 1;
  // The cell of an angle; monotone in v, so a value range maps to a cell range.
  // (Truncation is floor for the non-negative values it sees.)
  int Cell(double v) const {
    const double f = (v - lo) * inv_c;
    if (!(f >= 0)) return 0;  // also NaN
    return f >= n - 1 ? n - 1 : static_cast<int>(f);
  }
  // Cells overlapping [v0, v1] (empty when first > last).
  void Range(double v0, double v1, int* first, int* last) const {
    const double f0 = (v0 - lo) * inv_c, f1 = (v1 - lo) * inv_c;
    if (!(f1 >= 0) || !(f0 < n)) {
      *first = 1;
      *last = 0;
      return;
    }
    *first = f0 < 0 ? 0 : static_cast<int>(f0);
    *last = f1 >= n - 1 ? n - 1 : static_cast<int>(f1);
  }
  // Squared distance from v to cell k's interval (0 inside), slightly under.
  double Dist2(double v, int k) const {
    constexpr double kFuzz = 1e-9;  // rad; double rounding of the cell bounds is ~1e-16
    const double a = lo + k * c - kFuzz, b = lo + (k + 1) * c + kFuzz;
    const double d = v < a ? a - v : (v > b ? v - b : 0.0);
    return d * d;
  }
};

// Per-thread scratch of the sibling search: one target box's entries sorted
// by orientation cell (yaw, roll column, then pitch cell), as separate arrays.
struct TargetIndex {
  CellAxis pitch, yaw, roll;
  double cell = 0;  // the cell width of every axis with a finite extent
  std::vector<float> p, y, r;
  std::vector<uint32_t> s;
  std::vector<uint32_t> cell_of;     // (m) cell of each entry, in box order
  std::vector<uint32_t> cell_start;  // (cells + 1)
  // The box's queries in cell order of their mirrored orientations, so that
  // consecutive queries read neighbouring cells.
  std::vector<Entry> queries;
  std::vector<uint32_t> query_cell, query_key, query_start;

  void Reserve(size_t max_entries, size_t max_cells, size_t max_queries) {
    queries.resize(max_queries);
    query_cell.resize(max_queries);
    query_key.resize(max_queries);
    query_start.resize(max_cells + 1);
    p.resize(max_entries);
    y.resize(max_entries);
    r.resize(max_entries);
    s.resize(max_entries);
    cell_of.resize(max_entries);
    cell_start.resize(max_cells + 1);
  }
};

// Queries of a target box between two cancel polls in the sibling search.
constexpr size_t kPollQueries = 4096;

constexpr size_t CellBudget(size_t entries) { return std::max<size_t>(4096, 4 * entries); }

// Builds the orientation grid of one target box: cells of width `cell` (the
// search radius over kCellsPerRadius), coarsened until the grid has at most
// CellBudget(m) cells.
void BuildTargetIndex(const Entry* e, size_t m, double cell, TargetIndex* ix) {
  float lo[3] = {std::numeric_limits<float>::infinity(), std::numeric_limits<float>::infinity(),
                 std::numeric_limits<float>::infinity()};
  float hi[3] = {-lo[0], -lo[1], -lo[2]};
  for (size_t j = 0; j < m; ++j) {
    const float v[3] = {e[j].pitch, e[j].yaw, e[j].roll};
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], v[a]);
      hi[a] = std::max(hi[a], v[a]);
    }
  }
  CellAxis* axes[3] = {&ix->pitch, &ix->yaw, &ix->roll};
  const size_t budget = CellBudget(m);
  while (true) {
    size_t cells = 1;
    for (int a = 0; a < 3; ++a) {
      CellAxis& ax = *axes[a];
      const double extent = static_cast<double>(hi[a]) - lo[a];
      ax.lo = std::isfinite(lo[a]) ? lo[a] : 0.0;
      ax.c = cell;
      ax.inv_c = 1.0 / cell;
      const double count = std::isfinite(extent) ? std::floor(extent * ax.inv_c) + 1 : 1;
      ax.n = count > static_cast<double>(budget) ? static_cast<int>(budget) + 1 : static_cast<int>(count);
      if (!std::isfinite(extent)) ax.c = std::numeric_limits<double>::infinity(), ax.inv_c = 0, ax.n = 1;
      cells *= static_cast<size_t>(ax.n);
      if (cells > budget) break;
    }
    if (cells <= budget) break;
    cell *= 1.5;  // coarser cells stay correct: a query scans a superset
  }
  ix->cell = cell;
  // Cells ordered (yaw, roll, pitch): a (yaw, roll) column is one pitch-sorted run of cells.
  const int np = ix->pitch.n, nr = ix->roll.n;
  const size_t cells = static_cast<size_t>(ix->yaw.n) * nr * np;
  uint32_t* start = ix->cell_start.data();
  std::fill(start, start + cells + 1, 0u);
  for (size_t j = 0; j < m; ++j) {
    const uint32_t k = static_cast<uint32_t>(
        (static_cast<size_t>(ix->yaw.Cell(e[j].yaw)) * nr + ix->roll.Cell(e[j].roll)) * np + ix->pitch.Cell(e[j].pitch));
    ix->cell_of[j] = k;
    ++start[k + 1];
  }
  for (size_t k = 0; k < cells; ++k) start[k + 1] += start[k];
  // Scatter with the cursors in start[k] (shifted back afterwards).
  for (size_t j = 0; j < m; ++j) {
    const uint32_t at = start[ix->cell_of[j]]++;
    ix->p[at] = e[j].pitch;
    ix->y[at] = e[j].yaw;
    ix->r[at] = e[j].roll;
    ix->s[at] = e[j].sample;
  }
  for (size_t k = cells; k > 0; --k) start[k] = start[k - 1];
  start[0] = 0;
}

// Orders a box's queries, the slots [seg_start[t], seg_end[t]) of `base` for
// each of n_seg segments, by the cell of their mirrored orientation (pitch,
// -yaw, -roll) into ix->queries / ix->query_key. Returns their number.
size_t SortQueries(const Entry* base, const uint32_t* seg_start, const uint32_t* seg_end, int n_seg, TargetIndex* ix) {
  const int np = ix->pitch.n, nr = ix->roll.n;
  const size_t cells = static_cast<size_t>(ix->yaw.n) * nr * np;
  uint32_t* start = ix->query_start.data();
  std::fill(start, start + cells + 1, 0u);
  size_t nq = 0;
  for (int t = 0; t < n_seg; ++t) {
    for (uint32_t i = seg_start[t]; i < seg_end[t]; ++i) {
      const Entry& q = base[i];
      const uint32_t k = static_cast<uint32_t>(
          (static_cast<size_t>(ix->yaw.Cell(-q.yaw)) * nr + ix->roll.Cell(-q.roll)) * np + ix->pitch.Cell(q.pitch));
      ix->query_cell[nq++] = k;
      ++start[k + 1];
    }
  }
  for (size_t k = 0; k < cells; ++k) start[k + 1] += start[k];
  size_t i = 0;
  for (int t = 0; t < n_seg; ++t) {
    for (uint32_t j = seg_start[t]; j < seg_end[t]; ++j, ++i) {
      const uint32_t k = ix->query_cell[i];
      const uint32_t at = start[k]++;
      ix->queries[at] = base[j];
      ix->query_key[at] = k;
    }
  }
  return nq;
}

// A run [begin, end) of a target index's entries.
struct Run {
  uint32_t begin, end;
};

// For up to 8 queries qs[0, count) (mirrored: pitch, -yaw, -roll), the
// smallest float sum of squares dp^2 + dy^2 + dr^2 to any entry of the runs.
void GroupMinSquares(const TargetIndex& ix, const Run* runs, int n_runs, const Entry* qs, int count, float* out) {
  const float* p = ix.p.data();
  const float* y = ix.y.data();
  const float* r = ix.r.data();
#if defined(__SSE2__)
  alignas(16) float qp[8], qy[8], qr[8];
  for (int l = 0; l < 8; ++l) {
    const Entry& e = qs[std::min(l, count - 1)];  // spare lanes repeat the last query
    qp[l] = e.pitch;
    qy[l] = -e.yaw;
    qr[l] = -e.roll;
  }
  const __m128 vp0 = _mm_load_ps(qp), vy0 = _mm_load_ps(qy), vr0 = _mm_load_ps(qr);
  const __m128 vp1 = _mm_load_ps(qp + 4), vy1 = _mm_load_ps(qy + 4), vr1 = _mm_load_ps(qr + 4);
  __m128 m0 = _mm_set1_ps(std::numeric_limits<float>::infinity()), m1 = m0;
  for (int k = 0; k < n_runs; ++k) {
    for (uint32_t j = runs[k].begin; j < runs[k].end; ++j) {
      const __m128 bp = _mm_set1_ps(p[j]), by = _mm_set1_ps(y[j]), br = _mm_set1_ps(r[j]);
      __m128 dp = _mm_sub_ps(bp, vp0), dy = _mm_sub_ps(by, vy0), dr = _mm_sub_ps(br, vr0);
      m0 = _mm_min_ps(_mm_add_ps(_mm_add_ps(_mm_mul_ps(dp, dp), _mm_mul_ps(dy, dy)), _mm_mul_ps(dr, dr)), m0);
      dp = _mm_sub_ps(bp, vp1), dy = _mm_sub_ps(by, vy1), dr = _mm_sub_ps(br, vr1);
      m1 = _mm_min_ps(_mm_add_ps(_mm_add_ps(_mm_mul_ps(dp, dp), _mm_mul_ps(dy, dy)), _mm_mul_ps(dr, dr)), m1);
    }
  }
  alignas(16) float m[8];
  _mm_store_ps(m, m0);
  _mm_store_ps(m + 4, m1);
  for (int l = 0; l < count; ++l) out[l] = m[l];
#else
  for (int l = 0; l < count; ++l) {
    const float qp = qs[l].pitch, qy = -qs[l].yaw, qr = -qs[l].roll;
    float m = std::numeric_limits<float>::infinity();
    for (int k = 0; k < n_runs; ++k) {
      for (uint32_t j = runs[k].begin; j < runs[k].end; ++j) {
        const float dp = p[j] - qp, dy = y[j] - qy, dr = r[j] - qr;
        const float x = dp * dp + dy * dy + dr * dr;
        m = x < m ? x : m;
      }
    }
    out[l] = m;
  }
#endif
}

// Calls fn(j) for the entries j in [j0, j1) whose float sum of squares from
// (qp, qy, qr) is <= keep.
template <typename Fn>
inline void ForEachWithin(const TargetIndex& ix, uint32_t j0, uint32_t j1, float qp, float qy, float qr, float keep,
                          Fn&& fn) {
  const float* p = ix.p.data();
  const float* y = ix.y.data();
  const float* r = ix.r.data();
  uint32_t j = j0;
#if defined(__SSE2__)
  const __m128 vp = _mm_set1_ps(qp), vy = _mm_set1_ps(qy), vr = _mm_set1_ps(qr), vk = _mm_set1_ps(keep);
  for (; j + 4 <= j1; j += 4) {
    const __m128 dp = _mm_sub_ps(_mm_loadu_ps(p + j), vp);
    const __m128 dy = _mm_sub_ps(_mm_loadu_ps(y + j), vy);
    const __m128 dr = _mm_sub_ps(_mm_loadu_ps(r + j), vr);
    const __m128 x = _mm_add_ps(_mm_add_ps(_mm_mul_ps(dp, dp), _mm_mul_ps(dy, dy)), _mm_mul_ps(dr, dr));
    int mask = _mm_movemask_ps(_mm_cmple_ps(x, vk));
    while (mask) {
      const int lane = __builtin_ctz(static_cast<unsigned>(mask));
      fn(j + lane);
      mask &= mask - 1;
    }
  }
#endif
  for (; j < j1; ++j) {
    const float dp = p[j] - qp, dy = y[j] - qy, dr = r[j] - qr;
    if (dp * dp + dy * dy + dr * dr <= keep) fn(j);
  }
}

// What a target box's queries share (pass 2): some lie in the back data, some
// do not, some lie in a slice other than the box's own forward box.
constexpr uint8_t kSomeBack = 1, kSomeFront = 2, kSliceDiffers = 4;
constexpr int kCellsPerRadius = 2;

// The out-of-range parameters of OrganizeSpace, each named by its field.
absl::Status CheckOrganizeParams(const LimbSpace& space, const OrganizeParams& p) {
  auto out_of = [](const OrganizeRange& r) {
    return absl::InvalidArgumentError(absl::StrCat("organize.", r.name, ": must be in ", r.Interval(), r.why));
  };
  if (!kOrganizeDutyFactor.Contains(p.duty_factor)) return out_of(kOrganizeDutyFactor);
  if (!kOrganizeToleranceDeg.Contains(p.tolerance_deg)) return out_of(kOrganizeToleranceDeg);
  if (!(p.step_length_cm > 0) || !std::isfinite(p.step_length_cm)) {
    return absl::InvalidArgumentError("organize.step_length: must be > 0");
  }
  if (!kOrganizeBoxCount.Contains(p.box_count)) return out_of(kOrganizeBoxCount);
  const int64_t n = space.size();
  if (n == 0 || n >= static_cast<int64_t>(kNoSample)) {
    return absl::InvalidArgumentError("organize: the explored space is empty or too large");
  }
  return absl::OkStatus();
}

// The working state of one OrganizeSpace call, shared by its phases (run in
// the order they are declared). Each phase reads what the earlier ones left
// and frees the scratch no later phase needs.
struct Organizer {
  Organizer(const LimbSpace& s, const OrganizeParams& params, ConstrainedSpace* out)
      : space(s),
        p(params),
        cs(*out),
        g(out->grid),
        n(s.size()),
        threads(std::max(1, params.threads > 0 ? params.threads : static_cast<int>(std::thread::hardware_concurrency()))),
        pos(s.positions_cm.data()),
        ang(s.angles_rad.data()),
        per((n + threads - 1) / threads) {}

  // Runs fn(t) for every thread t, fn(0) on this one.
  template <typename Fn>
  void RunThreads(Fn&& fn) const {
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back([&, t] { fn(t); });
    fn(0);
    for (auto& th : pool) th.join();
  }
  // Contiguous sample ranges, one per thread.
  void RangeOf(int t, int64_t* s0, int64_t* s1) const {
    *s0 = std::min(n, t * per);
    *s1 = std::min(n, *s0 + per);
  }
  // floor((v - min) * inv_box) clamped into [0, count): truncation is floor
  // once the value is known to be non-negative (std::floor is a libm call
  // without SSE4.1, and this runs twice per sample).
  int Coord(int axis, double v, int count) const {
    const double f = (v - min_cm[axis]) * inv_box;
    if (!(f >= 0)) return 0;  // also NaN
    return f >= count ? count - 1 : static_cast<int>(f);
  }
  // Box membership (§5) and the sibling's target box (§7): the mirrored
  // lateral box of the sample's own position, the same vertical box,
  // swing_boxes forward; -1 when that lies outside the grid.
  void BoxesOf(const float* pq, int64_t* box, int64_t* target) const {
    const int ix = Coord(0, pq[0] + g.shift_x_cm, g.nx), iy = Coord(1, pq[1], g.ny), iz = Coord(2, pq[2], g.nz);
    *box = g.Index(ix, iy, iz);
    *target = -1;
    const int tz = iz + cs.swing_boxes;
    if (tz < 0 || tz >= g.nz) return;
    const double xm = -(pq[0] + g.shift_x_cm);
    const double fm = (xm - min_cm[0]) * inv_box;
    if (!(fm >= 0) || fm >= g.nx) return;
    *target = g.Index(static_cast<int>(fm), iy, tz);
  }
  // hist[t][0][b]: samples of thread t in box b; hist[t][1][b]: its queries into b.
  uint32_t* HistOf(int t, int kind) { return hist.data() + (static_cast<size_t>(t) * 2 + kind) * nboxes; }
  // g.Coord(2, z) without the libm floor.
  int SliceOfZ(double z) const {
    const double f = (z - g.min_cm.z) / g.box_cm;
    if (!(f >= 0)) return 0;
    return f >= g.nz ? g.nz - 1 : static_cast<int>(f);
  }

  absl::Status BuildGrid();
  absl::Status CountBoxes();
  void LayOutTargets();
  absl::Status Scatter();
  absl::Status SearchSiblings();
  bool SearchTarget(size_t k, TargetIndex* ix, Run* runs, uint32_t* found);
  absl::Status SortFound();
  absl::Status BackAndSlices();

  const LimbSpace& space;
  const OrganizeParams& p;
  ConstrainedSpace& cs;
  BoxGrid& g;
  const int64_t n;
  const int threads;
  const float* pos;
  const float* ang;
  const int64_t per;
  // The grid (BuildGrid) and the sibling rule.
  int64_t nboxes = 0;
  double eps = 0, inv_box = 0, r2_eps = 0, reach = 0;
  double min_cm[3] = {0, 0, 0};
  // Pass 1 (CountBoxes): per-thread box histograms (then write cursors) and
  // each box's orientation range widened by the reach.
  std::vector<uint32_t> hist;
  std::vector<double> near;  // (nboxes x 6) lo - reach, then hi + reach per axis
  // The target boxes (LayOutTargets) and their entries and queries (Scatter).
  std::vector<uint32_t> targets;  // box index of each target, ascending
  std::vector<uint64_t> a_start{0}, q_start{0};
  // (targets x 2 threads): where each thread's query slots of a target start,
  // then where the queries it kept end.
  std::vector<uint32_t> q_seg;
  size_t n_targets = 0;
  uint64_t n_entries = 0, n_queries = 0;
  double back_limit = 0;
  std::vector<uint8_t> query_flags;  // (threads x nboxes) kSomeBack | kSomeFront | kSliceDiffers
  std::optional<ScratchArray<Entry>> entries, queries;
  // The sibling search's pairs per target (SearchSiblings), then in sample order (SortFound).
  double cell = 0;
  std::vector<uint32_t> found_count;
  uint64_t m = 0;
  std::vector<uint32_t> slice_of;  // (m) slice of each constrained sample (| kBack first)
};

// The box grid and its lateral shift for the requested step width. The
// neutral sample's x is the root over the neutral foot print; the neutral
// print sits at -x_offset.
absl::Status Organizer::BuildGrid() {
  if (p.grid) {
    g = *p.grid;
    if (!(g.box_cm > 0) || g.nx < 1 || g.ny < 1 || g.nz < 2) {
      return absl::InvalidArgumentError("organize: the given box grid is empty");
    }
  } else {
    // BoundingBox(space), in parallel (min and max are exact in any order).
    std::vector<Aabb> part(threads);
    RunThreads([&](int t) {
      int64_t s0, s1;
      RangeOf(t, &s0, &s1);
      float lo[3], hi[3];
      for (int a = 0; a < 3; ++a) lo[a] = std::numeric_limits<float>::infinity(), hi[a] = -lo[a];
      for (int64_t s = s0; s < s1; ++s) {
        for (int a = 0; a < 3; ++a) {
          lo[a] = std::min(lo[a], pos[3 * s + a]);
          hi[a] = std::max(hi[a], pos[3 * s + a]);
        }
      }
      part[t] = {{lo[0], lo[1], lo[2]}, {hi[0], hi[1], hi[2]}};
    });
    Aabb box = part[0];
    for (int t = 1; t < threads; ++t) {
      for (int a = 0; a < 3; ++a) {
        box.min[a] = std::min(box.min[a], part[t].min[a]);
        box.max[a] = std::max(box.max[a], part[t].max[a]);
      }
    }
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
    // The counts in double first: a space much wider than it is long would
    // overflow int and allocate per-box tables beyond any memory.
    const double nx = std::max(1.0, std::ceil((g.max_cm.x - g.min_cm.x) / g.box_cm));
    const double ny = std::max(1.0, std::ceil((g.max_cm.y - g.min_cm.y) / g.box_cm));
    if (!(nx * ny * g.nz <= static_cast<double>(kMaxBoxes))) {
      return absl::FailedPreconditionError(absl::StrCat(
          "organize.box_count: the box grid would have ", nx * ny * g.nz, " boxes (more than ", kMaxBoxes,
          "): the explored space is ", box.max.x - box.min.x, " x ", box.max.y - box.min.y, " cm across but only ",
          extent_z, " cm along the travel axis; lower organize.box_count"));
    }
    g.nx = static_cast<int>(nx);
    g.ny = static_cast<int>(ny);
  }
  cs.swing_boxes = static_cast<int>(std::lround(cs.timing.swing_cm / g.box_cm));
  cs.dual_support_slices = static_cast<int>(std::lround(cs.timing.dual_support_cm / g.box_cm));
  nboxes = g.BoxCount();
  eps = cs.tolerance_rad;
  inv_box = 1.0 / g.box_cm;
  min_cm[0] = g.min_cm.x, min_cm[1] = g.min_cm.y, min_cm[2] = g.min_cm.z;
  return absl::OkStatus();
}

// Pass 1: per thread, the samples per box, the queries per target box and
// each box's orientation range (range[t][b]: min pitch, yaw, roll, then max
// pitch, yaw, roll of its samples in b).
absl::Status Organizer::CountBoxes() {
  AssignPrepared(hist, static_cast<size_t>(threads) * 2 * nboxes);
  std::vector<float> range;
  AssignPrepared(range, static_cast<size_t>(threads) * nboxes * 6, std::numeric_limits<float>::infinity());
  RunThreads([&](int t) {
    int64_t s0, s1;
    RangeOf(t, &s0, &s1);
    uint32_t* in_box = HistOf(t, 0);
    uint32_t* queries = HistOf(t, 1);
    float* rng = range.data() + static_cast<size_t>(t) * nboxes * 6;
    for (int64_t s = s0; s < s1; ++s) {
      if ((s & 0xffff) == 0 && p.control.IsCancelled()) return;
      int64_t b, tb;
      BoxesOf(pos + 3 * s, &b, &tb);
      ++in_box[b];
      if (tb >= 0) ++queries[tb];
      float* r = rng + 6 * b;  // the max is kept negated, so both are mins
      for (int a = 0; a < 3; ++a) {
        const float v = ang[3 * s + a];
        r[a] = std::min(r[a], v);
        r[3 + a] = std::min(r[3 + a], -v);
      }
    }
  });
  if (p.control.IsCancelled()) return absl::CancelledError("organize: cancelled");
  // Merged into thread 0's ranges, as [lo - reach, hi + reach]: a query
  // whose mirrored orientation lies outside that on some axis has no
  // candidate in the box (see the sibling search below).
  r2_eps = 3.0 * eps * eps;
  reach = std::sqrt(r2_eps * (1 + 2e-5)) + 1e-9;  // per-axis bound on a candidate's offset
  AssignPrepared(near, static_cast<size_t>(nboxes) * 6, 0.0);
  for (int64_t b = 0; b < nboxes; ++b) {
    for (int a = 0; a < 6; ++a) {
      float m = range[6 * b + a];
      for (int t = 1; t < threads; ++t) m = std::min(m, range[(static_cast<size_t>(t) * nboxes + b) * 6 + a]);
      near[6 * b + a] = a < 3 ? static_cast<double>(m) - reach : -static_cast<double>(m) + reach;
    }
  }
  return absl::OkStatus();
}

// Target boxes that are non-empty and queried. Their entries (A) and the
// queries into them (Q) are laid out box by box, thread by thread: in
// ascending sample order within a box. hist becomes the write cursors
// (kNoSample: not kept).
void Organizer::LayOutTargets() {
  uint64_t a = 0, q = 0;
  for (int64_t b = 0; b < nboxes; ++b) {
    uint64_t in_box = 0, queries = 0;
    for (int t = 0; t < threads; ++t) in_box += HistOf(t, 0)[b], queries += HistOf(t, 1)[b];
    const bool kept = in_box > 0 && queries > 0;
    for (int t = 0; t < threads; ++t) {
      uint32_t& ca = HistOf(t, 0)[b];
      uint32_t& cq = HistOf(t, 1)[b];
      const uint32_t na = ca, nq = cq;
      ca = kept ? static_cast<uint32_t>(a) : kNoSample;
      cq = kept ? static_cast<uint32_t>(q) : kNoSample;
      if (kept) a += na, q += nq;
    }
    if (kept) {
      for (int t = 0; t < threads; ++t) q_seg.push_back(HistOf(t, 1)[b]);
      for (int t = 0; t < threads; ++t) q_seg.push_back(0);
      targets.push_back(static_cast<uint32_t>(b));
      a_start.push_back(a);
      q_start.push_back(q);
    }
  }
  n_targets = targets.size();
  n_entries = a_start.back(), n_queries = q_start.back();
}

// Pass 2: scatter angles into A and Q; the visual summary per box on the
// way. Per thread and target box, what its queries' slices and back flags
// are (kSomeBack, kSomeFront, kSliceDiffers), so that a target box whose
// queries agree needs no positions. Back data: at least L behind the front
// of the space. Slice data: by forward box, g.Coord(2, z) (which divides
// where the box membership multiplies by the inverse, so the two can differ
// by one at a boundary).
absl::Status Organizer::Scatter() {
  back_limit = g.max_cm.z - cs.timing.step_length_cm;
  AssignPrepared(query_flags, static_cast<size_t>(threads) * nboxes, uint8_t{0});
  entries.emplace(n_entries);
  queries.emplace(n_queries);
  std::vector<float> box_best;
  AssignPrepared(box_best, static_cast<size_t>(threads) * nboxes, std::numeric_limits<float>::infinity());
  RunThreads([&](int t) {
    int64_t s0, s1;
    RangeOf(t, &s0, &s1);
    uint32_t* ca = HistOf(t, 0);
    uint32_t* cq = HistOf(t, 1);
    float* best = box_best.data() + static_cast<size_t>(t) * nboxes;
    uint8_t* flags = query_flags.data() + static_cast<size_t>(t) * nboxes;
    Entry* e_out = entries->data();
    Entry* q_out = queries->data();
    for (int64_t s = s0; s < s1; ++s) {
      if ((s & 0xffff) == 0 && p.control.IsCancelled()) return;
      int64_t b, tb;
      BoxesOf(pos + 3 * s, &b, &tb);
      const Entry e{ang[3 * s], ang[3 * s + 1], ang[3 * s + 2], static_cast<uint32_t>(s)};
      best[b] = std::min(best[b], e.pitch * e.pitch + e.yaw * e.yaw + e.roll * e.roll);
      if (ca[b] != kNoSample) e_out[ca[b]++] = e;
      if (tb >= 0 && cq[tb] != kNoSample) {
        const double* w = near.data() + 6 * tb;
        const double v[3] = {e.pitch, -e.yaw, -e.roll};
        if (!(v[0] >= w[0] && v[0] <= w[3] && v[1] >= w[1] && v[1] <= w[4] && v[2] >= w[2] && v[2] <= w[5])) {
          continue;  // (also NaN)
        }
        q_out[cq[tb]++] = e;
        const double z = pos[3 * s + 2];
        flags[tb] |= z <= back_limit ? kSomeBack : kSomeFront;
        if (SliceOfZ(z) != b / (static_cast<int64_t>(g.nx) * g.ny)) flags[tb] |= kSliceDiffers;
      }
    }
  });
  // The queries each thread kept: its segment of a target's slots ends at its cursor.
  for (size_t k = 0; k < targets.size(); ++k) {
    for (int t = 0; t < threads; ++t) q_seg[(2 * k + 1) * threads + t] = HistOf(t, 1)[targets[k]];
  }
  std::vector<uint32_t>().swap(hist);
  if (p.control.IsCancelled()) return absl::CancelledError("organize: cancelled");
  // Visual summary: smallest RMS orientation change from neutral per box.
  AssignPrepared(cs.box_min_rms_rad, nboxes, std::numeric_limits<float>::quiet_NaN());
  for (int64_t b = 0; b < nboxes; ++b) {
    float best = box_best[b];
    for (int t = 1; t < threads; ++t) best = std::min(best, box_best[static_cast<size_t>(t) * nboxes + b]);
    if (best != std::numeric_limits<float>::infinity()) cs.box_min_rms_rad[b] = std::sqrt(best / 3.0f);
  }
  return absl::OkStatus();
}

// Sibling search (§7), per target box. RMS < eps means dp^2 + dy^2 + dr^2
// < R^2 with R = sqrt(3) eps, so every candidate of a query lies within R
// of its mirrored orientation (pitch, -yaw, -roll) on each axis. The box's
// entries are indexed by an orientation grid of cells of R / kCellsPerRadius
// (ordered yaw, roll, pitch: a (yaw, roll) column is one run over its pitch
// cells), and its queries are grouped by the cell their mirrored
// orientation falls in: a group scans the runs within kCellsPerRadius cells
// of its own, 8 queries at a time, for each query's smallest float sum of
// squares. Only a query with that minimum below R^2 (with a relative
// margin of 1e-5 for float rounding) takes the exact double rule (nearest
// MirroredRmsOffset below eps, ties: the lower sample index) over the
// candidates within 1e-5 of its minimum, so the choice is the exhaustive
// search's. Found pairs overwrite the box's query slots in order.
absl::Status Organizer::SearchSiblings() {
  cell = reach / kCellsPerRadius * (1 + 1e-6);
  found_count.assign(n_targets, 0);
  size_t max_entries = 0, max_queries = 0;
  for (size_t k = 0; k < n_targets; ++k) {
    max_entries = std::max<size_t>(max_entries, a_start[k + 1] - a_start[k]);
    max_queries = std::max<size_t>(max_queries, q_start[k + 1] - q_start[k]);
  }
  // Largest boxes first, for balance.
  std::vector<uint32_t> order(n_targets);
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](uint32_t x, uint32_t y) {
    const uint64_t wx = (a_start[x + 1] - a_start[x]) + (q_start[x + 1] - q_start[x]);
    const uint64_t wy = (a_start[y + 1] - a_start[y]) + (q_start[y + 1] - q_start[y]);
    return wx > wy || (wx == wy && x < y);
  });
  std::atomic<size_t> next_target{0};
  std::atomic<uint64_t> queries_done{0};
  std::atomic<bool> cancelled{false};
  RunThreads([&](int) {
    TargetIndex ix;
    ix.Reserve(max_entries, CellBudget(max_entries), max_queries);
    constexpr int kSpan = 2 * kCellsPerRadius + 1;
    Run runs[kSpan * kSpan];
    for (size_t o = next_target.fetch_add(1); o < n_targets; o = next_target.fetch_add(1)) {
      if (cancelled.load(std::memory_order_relaxed)) return;
      const size_t k = order[o];
      if (p.control.IsCancelled() || !SearchTarget(k, &ix, runs, &found_count[k])) {
        cancelled = true;
        return;
      }
      const size_t nq = q_start[k + 1] - q_start[k];
      const uint64_t done = queries_done.fetch_add(nq) + nq;
      if (p.control.on_progress && n_queries > 0) {
        p.control.on_progress(static_cast<double>(done) / static_cast<double>(n_queries));
      }
    }
  });
  if (cancelled || p.control.IsCancelled()) return absl::CancelledError("organize: cancelled");
  return absl::OkStatus();
}

// The siblings of target k's queries (see SearchSiblings), written over its
// query slots; their count in `*found`. False when cancelled.
bool Organizer::SearchTarget(size_t k, TargetIndex* index, Run* runs, uint32_t* found_out) {
  TargetIndex& ix = *index;
  BuildTargetIndex(entries->data() + a_start[k], a_start[k + 1] - a_start[k], cell, &ix);
  const int np = ix.pitch.n, nr = ix.roll.n, ny = ix.yaw.n;
  // Cells may have been coarsened: the reach in cells, per axis.
  const int span = std::min(kCellsPerRadius, static_cast<int>(std::ceil(reach / ix.cell)));
  const uint32_t* start = ix.cell_start.data();
  Entry* q_begin = queries->data() + q_start[k];
  uint32_t found = 0;
  // The queries' slice and back flag: shared by all, or read per pair.
  uint8_t flags = 0;
  for (int t = 0; t < threads; ++t) flags |= query_flags[static_cast<size_t>(t) * nboxes + targets[k]];
  const bool uniform = !(flags & kSliceDiffers) && (flags & (kSomeBack | kSomeFront)) != (kSomeBack | kSomeFront);
  const uint32_t uniform_slice =
      static_cast<uint32_t>(targets[k] / (static_cast<int64_t>(g.nx) * g.ny) - cs.swing_boxes) |
      ((flags & kSomeBack) ? kBack : 0u);
  // Calls visit(j0, j1) for the pitch runs of every column within radius^2 r2 of (qp, qy, qr).
  auto for_each_run = [&](double qp, double qy, double qr, double r2, auto&& visit) {
    const double radius = std::sqrt(r2) + 1e-9;
    int y0, y1, r0, r1;
    ix.yaw.Range(qy - radius, qy + radius, &y0, &y1);
    ix.roll.Range(qr - radius, qr + radius, &r0, &r1);
    for (int cy = y0; cy <= y1; ++cy) {
      const double dy2 = ix.yaw.Dist2(qy, cy);
      if (dy2 > r2) continue;
      for (int cr = r0; cr <= r1; ++cr) {
        const double d2 = dy2 + ix.roll.Dist2(qr, cr);
        if (d2 > r2) continue;
        const double h = std::sqrt(r2 - d2) + 1e-9;
        int p0, p1;
        ix.pitch.Range(qp - h, qp + h, &p0, &p1);
        if (p0 > p1) continue;
        const size_t col = (static_cast<size_t>(cy) * nr + cr) * np;
        const uint32_t j0 = start[col + p0], j1 = start[col + p1 + 1];
        if (j0 < j1) visit(j0, j1);
      }
    }
  };
  const uint32_t* seg = q_seg.data() + 2 * k * threads;
  const size_t kept = SortQueries(queries->data(), seg, seg + threads, threads, &ix);
  size_t next_poll = kPollQueries;  // one box may hold most of the space: poll within it
  for (size_t i0 = 0; i0 < kept;) {
    if (i0 >= next_poll) {
      next_poll = i0 + kPollQueries;
      if (p.control.IsCancelled()) return false;
    }
    const uint32_t key = ix.query_key[i0];
    size_t i1 = i0 + 1;
    while (i1 < kept && ix.query_key[i1] == key) ++i1;
    // The group's runs: columns within `span` cells, pitch cells within `span`.
    const int cp = static_cast<int>(key % np), cr = static_cast<int>((key / np) % nr),
              cy = static_cast<int>(key / (static_cast<uint32_t>(np) * nr));
    const int p0 = std::max(0, cp - span), p1 = std::min(np - 1, cp + span);
    int n_runs = 0;
    for (int y = std::max(0, cy - span); y <= std::min(ny - 1, cy + span); ++y) {
      for (int r = std::max(0, cr - span); r <= std::min(nr - 1, cr + span); ++r) {
        const size_t col = (static_cast<size_t>(y) * nr + r) * np;
        const uint32_t j0 = start[col + p0], j1 = start[col + p1 + 1];
        if (j0 < j1) runs[n_runs++] = {j0, j1};
      }
    }
    if (n_runs == 0) {
      i0 = i1;
      continue;
    }
    for (size_t b0 = i0; b0 < i1; b0 += 8) {
      const int count = static_cast<int>(std::min<size_t>(8, i1 - b0));
      float min_f[8];
      GroupMinSquares(ix, runs, n_runs, ix.queries.data() + b0, count, min_f);
      for (int l = 0; l < count; ++l) {
        if (!(static_cast<double>(min_f[l]) <= r2_eps * (1 + 1e-5))) continue;
        const Entry& q = ix.queries[b0 + l];
        const float qp = q.pitch, qy = -q.yaw, qr = -q.roll;
        // A float at or above min_f (1 + 1e-5) + 1e-30: a superset of the candidates is harmless.
        const float keep = std::nextafter(static_cast<float>(static_cast<double>(min_f[l]) * (1 + 1e-5) + 1e-30),
                                          std::numeric_limits<float>::infinity());
        const float a[3] = {q.pitch, q.yaw, q.roll};
        double best = eps;
        uint32_t best_s = kNoSample;
        // Usually a small ball: the nearest candidate is much closer than eps.
        for_each_run(qp, qy, qr, static_cast<double>(keep) * (1 + 2e-5) + 1e-30, [&](uint32_t j0, uint32_t j1) {
          ForEachWithin(ix, j0, j1, qp, qy, qr, keep, [&](uint32_t j) {
            const float b[3] = {ix.p[j], ix.y[j], ix.r[j]};
            const double d = MirroredRmsOffset(a, b);
            if (d < best || (d == best && best_s != kNoSample && ix.s[j] < best_s)) {
              best = d;
              best_s = ix.s[j];
            }
          });
        });
        if (best_s == kNoSample) continue;
        uint32_t slice = uniform_slice;
        if (!uniform) {
          const double z = pos[3 * static_cast<size_t>(q.sample) + 2];
          slice = static_cast<uint32_t>(SliceOfZ(z)) | (z <= back_limit ? kBack : 0u);
        }
        const Found f{q.sample, best_s, static_cast<float>(best), slice};
        std::memcpy(q_begin + found++, &f, sizeof f);  // the queries were copied out
      }
    }
    i0 = i1;
  }
  *found_out = found;
  return true;
}

// Found pairs into sample order: an LSD radix sort in two passes of `half`
// bits each (sample < n < 2^32); the first pass reads the query slots.
absl::Status Organizer::SortFound() {
  for (size_t k = 0; k < n_targets; ++k) m += found_count[k];
  int bits = 1;
  while (bits < 32 && (uint64_t{1} << bits) < static_cast<uint64_t>(n)) ++bits;
  const int half = (bits + 1) / 2;
  const uint32_t mask = (uint32_t{1} << half) - 1;
  std::vector<uint32_t> count(size_t{1} << half);
  auto read_found = [&](auto&& fn) {
    for (size_t k = 0; k < n_targets; ++k) {
      const Entry* slots = queries->data() + q_start[k];
      for (uint32_t i = 0; i < found_count[k]; ++i) {
        Found f;
        std::memcpy(&f, slots + i, sizeof f);
        fn(f);
      }
    }
  };
  read_found([&](const Found& f) { ++count[f.sample & mask]; });
  uint32_t run = 0;
  for (uint32_t& c : count) {
    const uint32_t x = c;
    c = run;
    run += x;
  }
  ScratchArray<Found> low(m);
  read_found([&](const Found& f) { low[count[f.sample & mask]++] = f; });
  std::fill(count.begin(), count.end(), 0u);
  for (uint64_t i = 0; i < m; ++i) ++count[low[i].sample >> half];
  run = 0;
  for (uint32_t& c : count) {
    const uint32_t x = c;
    c = run;
    run += x;
  }
  AssignPrepared(cs.samples, m);
  AssignPrepared(cs.siblings, m);
  AssignPrepared(cs.sibling_rms_rad, m);
  AssignPrepared(slice_of, m);
  for (uint64_t i = 0; i < m; ++i) {
    const Found& f = low[i];
    const uint32_t at = count[f.sample >> half]++;
    cs.samples[at] = f.sample;
    cs.siblings[at] = f.sibling;
    cs.sibling_rms_rad[at] = f.rms;
    slice_of[at] = f.slice;
  }
  if (cs.samples.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "organize: the constrained space is empty: no sample has a mirrored sibling ", cs.timing.swing_cm,
        " cm forward within ", cs.tolerance_rad * kRadToDeg,
        " deg; shorten organize.step_length, raise organize.tolerance_deg or lower organize.duty_factor"));
  }
  return absl::OkStatus();
}

// Back data (ascending positions into samples) and slice data (CSR by
// forward box); some RD in the back data must have a non-empty RLU slice.
absl::Status Organizer::BackAndSlices() {
  size_t n_back = 0;
  cs.slice_start.assign(g.nz + 1, 0);
  for (uint32_t s : slice_of) {
    n_back += (s & kBack) != 0;
    ++cs.slice_start[(s & ~kBack) + 1];
  }
  if (n_back == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "organize: no constrained sample lies a step length (", cs.timing.step_length_cm,
        " cm) behind the front of the space; shorten organize.step_length"));
  }
  AssignPrepared(cs.back, n_back);
  std::partial_sum(cs.slice_start.begin(), cs.slice_start.end(), cs.slice_start.begin());
  AssignPrepared(cs.slice_items, m);
  {
    std::vector<uint32_t> fill(cs.slice_start.begin(), cs.slice_start.end() - 1);
    size_t b = 0;
    for (size_t i = 0; i < m; ++i) {
      const uint32_t s = slice_of[i];
      if (s & kBack) cs.back[b++] = static_cast<uint32_t>(i);
      cs.slice_items[fill[s & ~kBack]++] = static_cast<uint32_t>(i);
      slice_of[i] = s & ~kBack;
    }
  }
  bool any_pair = false;
  for (uint32_t bi : cs.back) {
    const int64_t z = static_cast<int64_t>(slice_of[bi]) + cs.dual_support_slices;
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
  return absl::OkStatus();
}

}  // namespace

absl::Status OrganizeSpace(const LimbSpace& space, const OrganizeParams& p, ConstrainedSpace* out) {
  if (absl::Status s = CheckOrganizeParams(space, p); !s.ok()) return s;
  ConstrainedSpace& cs = *out;
  cs = ConstrainedSpace{};
  cs.explored_count = space.size();
  cs.timing = GaitTiming::Make(p.duty_factor, p.step_length_cm);
  cs.tolerance_rad = p.tolerance_deg * kDegToRad;
  Organizer o(space, p, out);
  for (absl::Status (Organizer::*phase)() : {&Organizer::BuildGrid, &Organizer::CountBoxes}) {
    if (absl::Status s = (o.*phase)(); !s.ok()) return s;
  }
  o.LayOutTargets();
  for (absl::Status (Organizer::*phase)() :
       {&Organizer::Scatter, &Organizer::SearchSiblings, &Organizer::SortFound, &Organizer::BackAndSlices}) {
    if (absl::Status s = (o.*phase)(); !s.ok()) return s;
  }
  if (p.control.on_progress) p.control.on_progress(1.0);
  return absl::OkStatus();
}

}  // namespace gaga
