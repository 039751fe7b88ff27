// Peer: OpenCV 4.6 cv::imread of the same fr1_xyz frame pairs as benches/dataset.rs
// (every (n/40)-th pair, RGB JPEG as 8UC3, depth PNG unchanged as 16UC1), median per pair.
// Build and run:
//   g++ -O2 opencv_imread.cpp -o /tmp/opencv_imread $(pkg-config --cflags --libs opencv4)
//   /tmp/opencv_imread ../../../../../shared/data/tum/fr1_xyz
#include <opencv2/imgcodecs.hpp>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>
#include <algorithm>
int main(int argc, char** argv) {
  std::string root = argv[1];
  auto read_list = [&](const std::string& name) {
    std::vector<std::string> out; std::ifstream f(root + "/" + name); std::string line;
    while (std::getline(f, line)) { if (line.empty() || line[0] == '#') continue; std::istringstream s(line); std::string t, p; s >> t >> p; out.push_back(root + "/" + p); }
    return out; };
  auto rgb = read_list("rgb.txt"), depth = read_list("depth.txt");
  size_t n = std::min(rgb.size(), depth.size()), step = n / 40;
  std::vector<double> both, r_only, d_only;
  for (int rep = 0; rep < 3; ++rep)
    for (size_t i = 0; i < n; i += step) {
      auto t0 = std::chrono::steady_clock::now();
      cv::Mat a = cv::imread(rgb[i], cv::IMREAD_COLOR);
      auto t1 = std::chrono::steady_clock::now();
      cv::Mat b = cv::imread(depth[i], cv::IMREAD_UNCHANGED);
      auto t2 = std::chrono::steady_clock::now();
      if (a.empty() || b.empty() || b.type() != CV_16UC1) { std::fprintf(stderr, "bad %zu\n", i); return 1; }
      r_only.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      d_only.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
      both.push_back(std::chrono::duration<double, std::milli>(t2 - t0).count());
    }
  auto med = [](std::vector<double> v) { std::sort(v.begin(), v.end()); return v[v.size() / 2]; };
  std::printf("opencv imread: pair %.3f ms, rgb jpeg %.3f ms, depth png %.3f ms (median of %zu)\n", med(both), med(r_only), med(d_only), both.size());
}
