#include <gtest/gtest.h>

#include <sstream>

#include "autoshaper/identification/csv_reader.hpp"

namespace autoshaper::identification {
namespace {

TEST(CsvReader, ReadsRowsWithColumnsInAnyOrder) {
  std::istringstream in("measured, time_s ,Target,extra\r\n1.5,0.001,2,x\n\n# note\n1.25,0.002,2,y\n");
  CsvReader r(in);
  CsvRow row;
  ASSERT_TRUE(r.next(row));
  EXPECT_DOUBLE_EQ(row.time_s, 0.001);
  EXPECT_DOUBLE_EQ(row.target, 2.0);
  EXPECT_DOUBLE_EQ(row.measured, 1.5);
  EXPECT_EQ(row.line, 2u);
  ASSERT_TRUE(r.next(row));
  EXPECT_EQ(row.line, 5u);
  EXPECT_FALSE(r.next(row));
  EXPECT_EQ(r.rows_read(), 2u);
  EXPECT_EQ(r.skipped_lines(), 0u);
}

TEST(CsvReader, StrictModeThrowsOnNanWithTheLineNumber) {
  std::istringstream in("time_s,target,measured\n0,0,0\n0.001,0,nan\n");
  CsvOptions o;
  o.strict = true;
  CsvReader r(in, o);
  CsvRow row;
  ASSERT_TRUE(r.next(row));
  try {
    r.next(row);
    FAIL() << "no exception";
  } catch (const CsvError& e) {
    EXPECT_EQ(e.line(), 3u);
    EXPECT_NE(std::string(e.what()).find("line 3: measured is nan"), std::string::npos) << e.what();
  }
}

TEST(CsvReader, LenientModeSkipsAndCountsBadLines) {
  std::istringstream in(
      "time_s,target,measured\n0,0,0\n0.001,abc,0\n0.002,0\n0.003,0,inf\n0.004,0,1e\n0.005,0,1\n");
  CsvReader r(in);
  CsvRow row;
  std::size_t rows = 0;
  while (r.next(row)) ++rows;
  EXPECT_EQ(rows, 2u);
  EXPECT_EQ(r.skipped_lines(), 4u);
  ASSERT_EQ(r.issues().size(), 4u);
  EXPECT_EQ(r.issues()[0].line, 3u);
  EXPECT_NE(r.issues()[0].message.find("target 'abc' is not a number"), std::string::npos);
  EXPECT_EQ(r.issues()[1].line, 4u);
  EXPECT_NE(r.issues()[1].message.find("2 fields"), std::string::npos);
}

TEST(CsvReader, RejectsTimestampsGoingBackwards) {
  std::istringstream in("time_s,target,measured\n0.002,0,0\n0.001,0,0\n0.003,0,0\n");
  CsvReader r(in);
  CsvRow row;
  ASSERT_TRUE(r.next(row));
  ASSERT_TRUE(r.next(row));
  EXPECT_DOUBLE_EQ(row.time_s, 0.003);
  ASSERT_EQ(r.issues().size(), 1u);
  EXPECT_EQ(r.issues()[0].line, 3u);
  EXPECT_NE(r.issues()[0].message.find("backwards"), std::string::npos);
}

TEST(CsvReader, EmptyInputAndBadHeaderThrow) {
  std::istringstream empty("");
  EXPECT_THROW(CsvReader{empty}, CsvError);
  std::istringstream bad("t,x,y\n0,0,0\n");
  try {
    CsvReader r(bad);
    FAIL() << "no exception";
  } catch (const CsvError& e) {
    EXPECT_EQ(e.line(), 1u);
    EXPECT_NE(std::string(e.what()).find("time_s, target and measured"), std::string::npos);
  }
}

}  // namespace
}  // namespace autoshaper::identification
