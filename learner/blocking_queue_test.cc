#include "learner/blocking_queue.h"

#include <thread>

#include "gtest/gtest.h"

namespace hanabi {
namespace {

TEST(BlockingQueueTest, KeepsOrderAndBoundsItsSize) {
  BlockingQueue<int> q(2);
  EXPECT_TRUE(q.Push(1));
  EXPECT_TRUE(q.Push(2));
  EXPECT_FALSE(q.Push(3, absl::Milliseconds(10))) << "full";
  EXPECT_EQ(q.Pop(), 1);
  EXPECT_TRUE(q.Push(3));
  EXPECT_EQ(q.Pop(), 2);
  EXPECT_EQ(q.Pop(), 3);
  EXPECT_EQ(q.Pop(absl::Milliseconds(10)), std::nullopt) << "empty";
}

TEST(BlockingQueueTest, CloseWakesWaitersAndDrains) {
  BlockingQueue<int> q(1);
  ASSERT_TRUE(q.Push(7));
  std::thread pusher([&] { EXPECT_FALSE(q.Push(8)); });  // blocks while full, then refused
  q.Close();
  pusher.join();
  EXPECT_EQ(q.Pop(), 7) << "what was queued is still delivered";
  EXPECT_EQ(q.Pop(), std::nullopt);
  EXPECT_FALSE(q.Push(9));
}

}  // namespace
}  // namespace hanabi
