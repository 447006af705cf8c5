// The progress line reads in the work's own unit, with its rate and the time left.
#include "progress.h"

#include <gtest/gtest.h>

namespace strata::apps {
namespace {

TEST(Progress, BytesWithRateAndTimeLeft) {
  const Progress p("reading survey.slog", 2'900'000'000, "B");
  EXPECT_EQ(p.Line(1'200'000'000, 4),
            "reading survey.slog   41%  1.2 GB / 2.9 GB  300.0 MB/s  6 s left");
  EXPECT_EQ(p.Line(0, 0), "reading survey.slog    0%  0 B / 2.9 GB");
}

TEST(Progress, CountsWithSeparators) {
  const Progress p("writing tiles", 28'700, "tiles");
  EXPECT_EQ(p.Line(12'040, 100),
            "writing tiles   42%  12,040 / 28,700 tiles  120 tiles/s  2:18 left");
  const Progress unknown("writing log", 0, "records");
  EXPECT_EQ(unknown.Line(1'234'567, 10), "writing log  1,234,567 records  123,456 records/s");
}

TEST(Progress, AFractionShowsNoMadeUpUnit) {
  const Progress p = Progress::Fraction("ingesting survey.slog");
  EXPECT_EQ(p.Line(570, 65), "ingesting survey.slog   57%  1:05 elapsed  49 s left");
  EXPECT_EQ(FormatDuration(3727), "1:02:07");
  EXPECT_EQ(FormatDuration(-1), "?");
}

}  // namespace
}  // namespace strata::apps
