// Issue 16: the host's verdict says when the tuning could not work (exit 5), an axis's end
// says "finished" apart from "stopped by a fault", and the plugin's event lines go on the
// host's time base.
#include "autoshaper/host/run_report.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "autoshaper/host/config.hpp"
#include "autoshaper/host/plugin_library.hpp"

namespace autoshaper::host {
namespace {

AxisRunInput good_axis() {
  AxisRunInput a;
  a.end = AxisEnd::finished;
  a.cycles = 10000;
  a.measurements = 9990;
  a.tuning = true;
  a.moved = true;
  a.identified_moves = 7;
  a.judged_moves = 9;
  return a;
}

TEST(RunReport, AFinishedRunWithFeedbackAndIdentificationIsDone) {
  const RunReport r = assess_run({good_axis(), good_axis()}, 0.05, 0);
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.verdict, "done");
  EXPECT_EQ(r.axes[0].end, AxisEnd::finished);
  EXPECT_NEAR(r.axes[0].missing_feedback_share, 0.001, 1e-12);
  EXPECT_NE(r.axes[0].summary.find("finished"), std::string::npos) << r.axes[0].summary;
  EXPECT_NE(r.axes[0].summary.find("7 of 9 moves identified"), std::string::npos)
      << r.axes[0].summary;
}

TEST(RunReport, MissingFeedbackBeyondTheShareIsExitFive) {
  AxisRunInput a = good_axis();
  a.measurements = 4200;  // 58 % of the cycles without a position, as in the issue
  const RunReport r = assess_run({good_axis(), a}, 0.05, 0);
  EXPECT_EQ(r.exit_code, 5);
  EXPECT_TRUE(r.axes[1].feedback_missing);
  EXPECT_FALSE(r.axes[0].feedback_missing);
  EXPECT_NE(r.verdict.find("axis 2: position feedback missing in 58.0 %"), std::string::npos)
      << r.verdict;
}

TEST(RunReport, ATuningAxisThatMovedAndWasNeverIdentifiedIsExitFive) {
  AxisRunInput a = good_axis();
  a.identified_moves = 0;
  RunReport r = assess_run({a}, 0.05, 0);
  EXPECT_EQ(r.exit_code, 5);
  EXPECT_TRUE(r.axes[0].never_identified);
  EXPECT_NE(r.verdict.find("never identified"), std::string::npos) << r.verdict;
  a.tuning = false;  // mode fixed: nothing to identify
  EXPECT_EQ(assess_run({a}, 0.05, 0).exit_code, 0);
  a.tuning = true;
  a.moved = false;  // held: nothing to identify from
  EXPECT_EQ(assess_run({a}, 0.05, 0).exit_code, 0);
}

TEST(RunReport, AFaultKeepsItsExitCodeAndSaysStoppedByAFault) {
  AxisRunInput a = good_axis();
  a.end = AxisEnd::stopped_by_fault;
  a.identified_moves = 0;
  const RunReport r = assess_run({a, good_axis()}, 0.05, 4);
  EXPECT_EQ(r.exit_code, 4);
  EXPECT_EQ(to_string(r.axes[0].end), "stopped by a fault");
  EXPECT_EQ(to_string(r.axes[1].end), "finished");
  EXPECT_EQ(to_string(AxisEnd::stopped_with_others), "stopped by another axis's fault");
}

TEST(RunReport, PluginEventsGoOnTheHostsTimeBase) {
  using std::chrono::nanoseconds;
  const std::string lines = R"({"axis":0,"event":"move","time_s":2.5,"time_ns":13500000000})"
                            "\n"
                            R"({"axis":0,"event":"command","time_s":0.0})"
                            "\n"
                            "not json\n";
  const std::string out =
      rebase_plugin_events(lines, nanoseconds(10'000'000'000), nanoseconds(14'000'000'000));
  std::vector<nlohmann::json> j;
  std::size_t start = 0;
  for (std::size_t end = out.find('\n'); end != std::string::npos;
       start = end + 1, end = out.find('\n', start))
    j.push_back(nlohmann::json::parse(out.substr(start, end - start), nullptr, false));
  ASSERT_EQ(j.size(), 3u);
  EXPECT_DOUBLE_EQ(j[0]["time_s"].get<double>(), 3.5);  // host: since it started
  EXPECT_DOUBLE_EQ(j[0]["axis_time_s"].get<double>(), 2.5);
  EXPECT_DOUBLE_EQ(j[1]["time_s"].get<double>(), 4.0);  // no time_ns: when it was taken
  EXPECT_TRUE(j[2].is_discarded());                     // passed as it was
}

TEST(HostConfig, ReadsTheSampleTimingAndFeedbackSettings) {
  const HostConfig c = parse_host_config(
      R"({"host":{"sample_offset_s":0.0002,"max_reply_latency_s":0.02,"max_missing_feedback_share":0.1},)"
      R"("axes":[{"node_id":1}]})");
  EXPECT_DOUBLE_EQ(c.sample_offset_s, 0.0002);
  EXPECT_DOUBLE_EQ(c.max_reply_latency_s, 0.02);
  EXPECT_DOUBLE_EQ(c.max_missing_feedback_share, 0.1);
  const HostConfig d = parse_host_config(R"({"axes":[{"node_id":1}]})");
  EXPECT_DOUBLE_EQ(d.max_missing_feedback_share, 0.05);
  EXPECT_THROW(
      parse_host_config(R"({"host":{"max_missing_feedback_share":2},"axes":[{"node_id":1}]})"),
      HostError);
}

}  // namespace
}  // namespace autoshaper::host
