// The worker half of one axis: it drains the samples of the real-time half, cuts the free decay
// after each move, identifies the modes, tracks them across moves, redesigns, publishes, checks
// the next moves and rolls back a shaper that made things worse. Not real-time: it allocates,
// and identification may take tens of milliseconds. One thread at a time (the worker, or a
// control thread while the worker is stopped or under the instance's lock).
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "autoshaper/identification/identify.hpp"
#include "autoshaper/identification/tracker.hpp"
#include "autoshaper/plugin/axis_rt.hpp"
#include "autoshaper/plugin/config.hpp"
#include "autoshaper/plugin/event_log.hpp"
#include "autoshaper/shaping/shortest_design.hpp"

namespace autoshaper::plugin {

// The residual vibration of one move: the free decay's peak after the shaped target rests.
struct MoveRecord {
  std::uint64_t index = 0;         // 1-based move number
  std::uint32_t shaper_id = 0;     // shaper used for the whole move (see mixed)
  bool mixed = false;              // the shaper changed (crossfade) during the move
  double end_s = 0.0;              // shaped target at rest (s, since the first sample)
  double distance = 0.0;           // |rest - previous rest| (drive units)
  double residual = 0.0;           // peak |measured - rest| over the window (drive units)
  double residual_ratio = 0.0;     // residual / distance
  double noise_std = 0.0;          // of the window (first differences)
  // The window's data were refused (spikes, NaN, a frozen or saturated sensor, timestamps out
  // of order): neither identified nor used to judge a shaper.
  bool rejected = false;
};


enum class TunerCommand { reidentify, freeze, roll_back, reset, set_mode };

class AxisTuner {
 public:
  AxisTuner(AxisConfig config, std::size_t axis_index, EventLog& events);
  ~AxisTuner();

  // Builds the real-time half for this cycle (the initial shaper, or the one in use before a
  // re-activation, placed on the cycle). The tuner keeps a pointer; the caller owns it and
  // must call detach() before destroying it. Throws InvalidArgument.
  std::unique_ptr<AxisRt> make_rt(double cycle_period_s, std::size_t ring_capacity);
  void detach();

  // Drains the samples and runs the loop on every move that ended.
  void poll();

  // A command; false with *error set when refused.
  bool command(TunerCommand command, std::string_view argument, std::string* error);

  // Test hook: the next analysed move uses these estimates instead of identifying.
  void inject_estimates(std::vector<identification::ModeEstimate> modes);

  nlohmann::json status() const;
  const std::vector<MoveRecord>& moves() const { return moves_; }
  TuningMode mode() const { return mode_; }
  std::uint32_t active_shaper_id() const;
  const shaping::Shaper& active_shaper() const;

 private:
  struct Record {
    std::uint32_t id = 0;
    shaping::Shaper shaper;
    std::vector<shaping::Mode> design_modes;
    // Of a redesign: the estimates it was designed for. A mode it shapes away may leave no
    // trace in later windows; the next redesign keeps it (with this estimate) until an
    // estimate near it replaces it.
    std::vector<identification::ModeEstimate> design_estimates;
    double drift_margin = 0.0;  // of a redesign: the margin it was designed with
    std::string description;
    std::string origin;  // initial, redesign, rollback, reset
    std::string family;  // of a redesign: "insensitivity", "zvd", ...
  };

  void on_sample(const Sample& s);
  void add_measurement(const Sample& s);  // into the open window
  void close_window();
  bool analyse(MoveRecord& move);  // identifies and tracks; true when confident
  // Data checks the identification cannot make (it only sees the samples kept): NaN/inf
  // measurements and timestamps out of order. A reason when the window must be refused.
  std::optional<std::pair<std::string, std::string>> window_fault() const;
  void reject_window(MoveRecord& move, const std::string& reason, const std::string& detail);
  void verify(const MoveRecord& move);
  void redesign(bool force);
  // kept_hz: design modes carried over from the shaper in use (shaped away, not seen).
  bool publish(Record record, double worst_v, const std::vector<double>& kept_hz = {});
  std::uint32_t publish_record(Record record);
  void prune_records();
  double time_s(std::int64_t ns) const;
  void log(const std::string& event, nlohmann::json fields);
  std::vector<identification::ModeEstimate> shaped_modes() const;
  // The drift the tracked frequency shows beyond its own uncertainty over the recent
  // identifications (relative), and the margin in force (docs/plugin.md, "Drift margin").
  double measured_drift() const;
  double drift_margin() const;

  AxisConfig config_;
  std::size_t index_;
  EventLog& events_;
  TuningMode mode_;
  bool frozen_ = false;
  AxisRt* rt_ = nullptr;
  double cycle_period_s_ = 0.0;
  identification::IdentificationOptions id_options_;
  identification::ModeTracker tracker_;
  std::optional<std::vector<identification::ModeEstimate>> injected_;

  // Shapers published (bounded: the one in use, the last good, the one under test).
  std::map<std::uint32_t, Record> records_;
  std::uint32_t next_id_ = 1;
  std::uint32_t initial_id_ = 0;
  std::uint32_t seen_active_id_ = 0;  // as seen in the sample stream
  std::uint32_t published_id_ = 0;    // the latest published (may still be pending)
  std::uint32_t last_good_id_ = 0;
  std::uint32_t verifying_id_ = 0;
  double verify_before_ = 0.0;      // mean residual ratio of the moves before the swap
  std::vector<double> verify_after_;
  std::vector<double> verify_after_abs_;
  double verify_noise_ = 0.0;
  int holdoff_moves_ = 0;
  bool force_next_ = false;  // re-identify: redesign even if the shaper in use still fits
  Record initial_;

  // Segmentation.
  bool have_sample_ = false;
  double last_sample_s_ = 0.0;
  std::int64_t last_sample_ns_ = 0;  // the newest sample's cycle time (the host's clock)
  std::int64_t t0_ns_ = 0;
  double last_shaped_ = 0.0;
  bool in_move_ = false;
  bool seen_move_ = false;
  std::uint32_t move_shaper_id_ = 0;
  bool move_mixed_ = false;
  bool window_open_ = false;
  double rest_position_ = 0.0;
  double previous_rest_ = 0.0;
  // What the last move end replaced, to undo it when the output moves on within the pause a
  // quantized slow start makes (kMovePauseS): the same move, not a new one.
  double undo_previous_rest_ = 0.0;
  bool undo_seen_move_ = false;
  std::int64_t move_end_ns_ = 0;
  double window_peak_ = 0.0;
  std::size_t window_cycles_ = 0;       // samples seen while the window was open
  std::size_t window_non_finite_ = 0;   // of them, measurements that were NaN or infinite
  std::size_t window_time_dropped_ = 0; // measurements not after the previous one (dropped)
  bool window_bad_ = false;             // set by analyse(): refused for bad data
  identification::FreeDecay window_;
  std::uint64_t move_count_ = 0;
  std::vector<MoveRecord> moves_;  // the last few (bounded)

  // Status.
  std::optional<MoveRecord> last_move_;
  std::vector<identification::ModeEstimate> last_estimate_;
  std::string last_identification_note_;
  std::optional<nlohmann::json> recommendation_;
  std::uint64_t swaps_published_ = 0, swaps_adopted_ = 0, rollbacks_ = 0, rejections_ = 0;
  std::uint64_t identified_moves_ = 0, unidentified_moves_ = 0;
  std::map<std::string, std::uint64_t> rejection_reasons_;
  std::uint64_t windows_rejected_ = 0;
  std::map<std::string, std::uint64_t> window_rejection_reasons_;
  std::string last_rejection_;

  // Redesign (worker only).
  shaping::DesignCache design_cache_{64};
  struct TrackedFrequency {
    double frequency_hz = 0.0;
    double std_hz = 0.0;
  };
  std::deque<TrackedFrequency> frequency_history_;  // dominant mode, since the last change
  double last_design_time_s_ = 0.0;
  bool shorter_swap_blocked_ = false;  // after a rollback, until a change is detected
};

}  // namespace autoshaper::plugin
