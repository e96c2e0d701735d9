#include "lidar_legs/persons.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <tuple>

namespace lidar_legs {

std::vector<Person> pair_legs(const std::vector<Leg>& legs, const PersonParams& params) {
  if (!(params.max_pair_distance >= 0.0) || !(params.lone_leg_error >= 0.0) || !(params.min_error >= 0.0)) {
    throw std::invalid_argument("persons: max_pair_distance, lone_leg_error and min_error must be >= 0");
  }
  std::vector<std::tuple<double, std::size_t, std::size_t>> pairs;
  for (std::size_t i = 0; i < legs.size(); ++i) {
    for (std::size_t j = i + 1; j < legs.size(); ++j) {
      const double d = std::hypot(legs[i].x - legs[j].x, legs[i].y - legs[j].y);
      if (d <= params.max_pair_distance) pairs.emplace_back(d, i, j);
    }
  }
  std::sort(pairs.begin(), pairs.end());
  std::vector<bool> used(legs.size(), false);
  std::vector<Person> persons;
  const auto floor = [&](double e) { return std::max(e, params.min_error); };
  for (const auto& [d, i, j] : pairs) {
    if (used[i] || used[j]) continue;
    used[i] = used[j] = true;
    const Leg& a = legs[i];
    const Leg& b = legs[j];
    Person p;
    p.x = 0.5 * (a.x + b.x);
    p.y = 0.5 * (a.y + b.y);
    const double hx = 0.5 * (a.x - b.x);
    const double hy = 0.5 * (a.y - b.y);
    p.ex = floor(std::sqrt(hx * hx + 0.5 * (a.sx * a.sx + b.sx * b.sx)));
    p.ey = floor(std::sqrt(hy * hy + 0.5 * (a.sy * a.sy + b.sy * b.sy)));
    p.score = 0.5 * (a.score + b.score);
    p.leg_a = static_cast<int>(i);
    p.leg_b = static_cast<int>(j);
    persons.push_back(p);
  }
  for (std::size_t i = 0; i < legs.size(); ++i) {
    if (used[i]) continue;
    const Leg& a = legs[i];
    Person p;
    p.x = a.x;
    p.y = a.y;
    p.ex = floor(std::hypot(a.sx, params.lone_leg_error));
    p.ey = floor(std::hypot(a.sy, params.lone_leg_error));
    p.score = a.score;
    p.leg_a = static_cast<int>(i);
    persons.push_back(p);
  }
  return persons;
}

}  // namespace lidar_legs
