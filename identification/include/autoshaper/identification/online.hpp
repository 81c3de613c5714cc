// The online path in one object, for the plugin's worker thread (not the real-time cycle: it
// allocates and runs the solver). Feed the samples copied out of the real-time ring; after
// each move's free decay has ended (the next move started), poll() identifies it, feeds the
// confident modes to the tracker and returns what it found.
//
//   OnlineIdentifier online(options);
//   ... online.push_target(t, target); online.push_measured(t, position); ...
//   for (const DecayEstimate& e : online.poll()) log(e);
//   const auto& modes = online.tracker().modes();   // combined across moves
//   if (online.tracker().changed()) ...             // a step change was detected: redesign
#pragma once

#include <vector>

#include "autoshaper/identification/identify.hpp"
#include "autoshaper/identification/tracker.hpp"

namespace autoshaper::identification {

class OnlineIdentifier {
 public:
  // Throws shaping::InvalidArgument when the options are not valid.
  explicit OnlineIdentifier(IdentificationOptions options = {}, TrackerOptions tracker = {});

  void push_target(double time_s, double target) { segmenter_.push_target(time_s, target); }
  void push_measured(double time_s, double value) { segmenter_.push_measured(time_s, value); }

  // Identifies every window completed since the last call, in order; each confident estimate
  // updates the tracker. Rejected windows come back with their rejection set.
  std::vector<DecayEstimate> poll();

  const ModeTracker& tracker() const { return tracker_; }
  ModeTracker& tracker() { return tracker_; }
  const IdentificationOptions& options() const { return options_; }

 private:
  IdentificationOptions options_;
  DecaySegmenter segmenter_;
  ModeTracker tracker_;
};

}  // namespace autoshaper::identification
