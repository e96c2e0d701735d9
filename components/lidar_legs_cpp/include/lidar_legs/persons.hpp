// Legs into persons.
//
// A standing or walking person shows a 2D laser at knee height two legs, often one when a leg hides
// the other. Two legs closer than `max_pair_distance` are paired into one person midway between them
// (closest pairs first, each leg in at most one person); a leg left over is still a person, at the leg,
// with an error grown by `lone_leg_error` because the hidden leg may be on either side.
#pragma once

#include <cstddef>
#include <vector>

namespace lidar_legs {

// A leg: a segment classified as one. Laser frame, metres.
struct Leg {
  double x = 0.0, y = 0.0;    // segment centroid (or median, see DetectorParams::use_median)
  double sx = 0.0, sy = 0.0;  // standard deviation of the segment's points along x and y
  double margin = 0.0;        // the classifier's boosted sum (> threshold: a leg)
  double score = 0.0;         // LegClassifier::score_of_margin(margin - threshold), (0.5, 1]
  std::size_t segment = 0;    // index of its segment among the scan's segments
};

struct Person {
  double x = 0.0, y = 0.0;    // laser frame, metres
  double ex = 0.0, ey = 0.0;  // pose error (one standard deviation) along x and y, metres
  double score = 0.0;         // mean score of its legs, [0, 1]
  int leg_a = -1, leg_b = -1; // indices into the legs it was made from; leg_b = -1 for a lone leg
};

struct PersonParams {
  // Two legs whose centres are at most this far apart (metres) are one person. 0.8 m covers a long
  // stride; two people rarely stand closer than that leg to leg.
  double max_pair_distance = 0.8;
  // Added (metres, in quadrature) to a lone leg's spread: where the unseen leg, hence the body, is.
  double lone_leg_error = 0.25;
  // Floor of each error component (metres): a segment of few points underestimates its own spread.
  double min_error = 0.05;
};

// Pairs legs into persons. A pair's error per axis is the root of (half the legs' separation)^2 plus
// the mean of their squared spreads; throws std::invalid_argument for negative parameters.
std::vector<Person> pair_legs(const std::vector<Leg>& legs, const PersonParams& params = {});

}  // namespace lidar_legs
