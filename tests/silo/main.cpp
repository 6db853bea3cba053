#include <gtest/gtest.h>

#include "kernels/simulation.hpp"

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  silodem::Runtime runtime(argc, argv);
  return RUN_ALL_TESTS();
}
