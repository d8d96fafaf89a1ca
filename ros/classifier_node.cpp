// plies_classifier_node: the reference work's ROS 1 classifier node, one for
// one, over the plies engine (docs/ros.md). A thin adapter: the engine
// predicts, plies::Vote decides; this file only moves messages.
//
//   /reskin               std_msgs/Float64MultiArray in   20 floats: (T, Bx, By, Bz) x 5 chips
//   /classifier_commands  std_msgs/String in              "start": reset engine and vote, collect; "end": publish
//   /classifier_output    std_msgs/Int64 out              the episode decision (class index; -1: nothing collected)
//   /classifier_proba     std_msgs/Float32MultiArray out  per reading while collecting: the K probabilities
//
// Private parameters: ~model (required), ~rule (log-proba), ~vote_length
// (160), ~precision (fp32), ~drop_temperatures (true), and the four topic
// names ~reskin_topic, ~commands_topic, ~output_topic, ~proba_topic.
//
// Threads: ros::spin() runs both callbacks on this one thread, so the engine
// and the vote need no lock (an Engine serves one thread at a time).
#include <ros/ros.h>
#include <std_msgs/Float32MultiArray.h>
#include <std_msgs/Float64MultiArray.h>
#include <std_msgs/Int64.h>
#include <std_msgs/String.h>

#include <cmath>
#include <cstddef>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "infer/engine.hpp"
#include "infer/vote.hpp"

namespace {

class ClassifierNode {
 public:
  ClassifierNode(ros::NodeHandle& nh, plies::Engine engine, plies::EpisodeRule rule, std::size_t vote_length,
                 bool drop_temperatures, const std::string& reskin_topic, const std::string& commands_topic,
                 const std::string& output_topic, const std::string& proba_topic)
      : engine_(std::move(engine)),
        vote_(vote_length, engine_.classes()),
        rule_(rule),
        drop_temperatures_(drop_temperatures),
        reading_(engine_.channels()) {
    // Everything a message needs is sized here, so the callbacks never allocate.
    proba_msg_.layout.dim.resize(1);
    proba_msg_.layout.dim[0].label = "class";
    proba_msg_.layout.dim[0].size = unsigned(engine_.classes());
    proba_msg_.layout.dim[0].stride = unsigned(engine_.classes());
    proba_msg_.data.assign(engine_.classes(), 0.0f);
    output_pub_ = nh.advertise<std_msgs::Int64>(output_topic, 10);
    proba_pub_ = nh.advertise<std_msgs::Float32MultiArray>(proba_topic, 1000);
    // Large queues: a 400 Hz burst must not be dropped while `end` is handled.
    reskin_sub_ = nh.subscribe(reskin_topic, 1000, &ClassifierNode::on_reading, this, ros::TransportHints().tcpNoDelay());
    commands_sub_ = nh.subscribe(commands_topic, 10, &ClassifierNode::on_command, this);
  }

 private:
  void on_reading(const std_msgs::Float64MultiArray::ConstPtr& msg) {
    if (!collecting_) return;  // between `end` and `start` the gripper is open: nothing to classify
    const std::vector<double>& d = msg->data;
    const std::size_t C = reading_.size();
    std::size_t n = 0;
    if (drop_temperatures_) {
      // (T, Bx, By, Bz) per chip: keep the three field values after each temperature.
      if (d.size() != C / 3 * 4) return refuse(d.size(), C / 3 * 4);
      for (std::size_t i = 0; i < d.size(); ++i)
        if (i % 4 != 0) reading_[n++] = float(d[i]);
    } else {
      if (d.size() != C) return refuse(d.size(), C);
      for (; n < C; ++n) reading_[n] = float(d[n]);
    }
    if (!engine_.push(reading_.data(), C, pred_)) {
      ROS_WARN_THROTTLE(1.0, "plies: reading %llu holds NaN or Inf: no prediction",
                        static_cast<unsigned long long>(readings_));
      ++readings_;
      return;
    }
    ++readings_;
    vote_.add(pred_);
    for (std::size_t k = 0; k < proba_msg_.data.size(); ++k) proba_msg_.data[k] = pred_.proba[k];
    proba_pub_.publish(proba_msg_);
  }

  void refuse(std::size_t got, std::size_t expected) {
    ROS_WARN_THROTTLE(1.0, "plies: a /reskin message of %zu floats, expected %zu%s: skipped", got, expected,
                      drop_temperatures_ ? " (4 per chip: temperature, x, y, z)" : "");
  }

  void on_command(const std_msgs::String::ConstPtr& msg) {
    if (msg->data == "start") {
      engine_.reset();  // grasp onset
      vote_.reset();
      readings_ = 0;
      collecting_ = true;
    } else if (msg->data == "end") {
      collecting_ = false;
      output_msg_.data = vote_.decide(rule_);
      if (output_msg_.data < 0)
        ROS_WARN("plies: 'end' with no valid reading since 'start': publishing -1");
      else
        ROS_INFO("plies: decided %s (class %lld, %s over the last %zu of %llu readings)",
                 engine_.class_names()[std::size_t(output_msg_.data)].c_str(), static_cast<long long>(output_msg_.data),
                 plies::episode_rule_name(rule_), vote_.size(), static_cast<unsigned long long>(readings_));
      output_pub_.publish(output_msg_);
    } else {
      ROS_WARN("plies: unknown command '%s' (expected start or end)", msg->data.c_str());
    }
  }

  plies::Engine engine_;
  plies::Vote vote_;
  plies::EpisodeRule rule_;
  bool drop_temperatures_;
  bool collecting_ = false;
  unsigned long long readings_ = 0;
  std::vector<float> reading_;  // [C]
  plies::Prediction pred_;
  std_msgs::Float32MultiArray proba_msg_;
  std_msgs::Int64 output_msg_;
  ros::Publisher output_pub_, proba_pub_;
  ros::Subscriber reskin_sub_, commands_sub_;
};

std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  // rosconsole prints INFO to stdout; line-buffered, its lines reach a log file
  // or roslaunch as they happen, not when a block fills.
  std::setvbuf(stdout, nullptr, _IOLBF, 0);
  ros::init(argc, argv, "plies_classifier");
  ros::NodeHandle nh, pnh("~");
  std::string model, rule_name, precision_name;
  int vote_length = 160;
  bool drop_temperatures = true;
  if (!pnh.getParam("model", model) || model.empty()) {
    ROS_FATAL("plies: ~model is not set (expected the path of a model file from 'plies train', e.g. _model:=knn.plies)");
    return 1;
  }
  // A parameter given with the wrong type is an error: ros::param falls back
  // to the default without a word (_vote_length:=abc had run with 160).
  auto typed = [&](const char* key, auto& value, const char* expected) {
    if (pnh.hasParam(key) && !pnh.getParam(key, value)) {
      ROS_FATAL("plies: ~%s is not %s", key, expected);
      return false;
    }
    return true;
  };
  rule_name = plies::episode_rule_name(plies::kDefaultEpisodeRule);
  precision_name = "fp32";
  std::string reskin = "/reskin", commands = "/classifier_commands", output = "/classifier_output",
              proba = "/classifier_proba";
  if (!typed("rule", rule_name, "a string") ||
      !typed("vote_length", vote_length, "an integer (a number of predictions, e.g. 160)") ||
      !typed("precision", precision_name, "a string") ||
      !typed("drop_temperatures", drop_temperatures, "true or false") ||
      !typed("reskin_topic", reskin, "a string") || !typed("commands_topic", commands, "a string") ||
      !typed("output_topic", output, "a string") || !typed("proba_topic", proba, "a string"))
    return 1;
  plies::EpisodeRule rule;
  if (!plies::parse_episode_rule(rule_name, rule)) {
    ROS_FATAL("plies: ~rule '%s' is not a rule (expected one of %s)", rule_name.c_str(), plies::kEpisodeRuleNames);
    return 1;
  }
  if (vote_length < 1 || std::size_t(vote_length) > plies::kMaxVoteWindow) {  // before the model loads
    ROS_FATAL("plies: ~vote_length %d (expected a number of predictions in 1..%zu)", vote_length, plies::kMaxVoteWindow);
    return 1;
  }
  plies::EngineOptions opt;
  if (!plies::stream::parse_precision(precision_name.c_str(), opt.precision)) {
    ROS_FATAL("plies: ~precision '%s' (expected fp32, bf16 or int8)", precision_name.c_str());
    return 1;
  }
  try {
    plies::Engine engine = plies::Engine::open(model, opt);
    if (drop_temperatures && engine.channels() % 3 != 0) {
      ROS_FATAL("plies: %s reads %zu channels, not 3 per chip: set _drop_temperatures:=false to pass /reskin through",
                model.c_str(), engine.channels());
      return 1;
    }
    std::string deep;  // what only a deep model has: weight precision, bilstm's trailing window
    if (engine.model().deep) deep = ", " + precision_name + " weights";
    if (engine.streaming_window()) deep += ", trailing window " + std::to_string(engine.streaming_window());
    ROS_INFO("plies: loaded %s: %s, %zu channels, %zu classes (%s)%s; %s over the last %d predictions",
             model.c_str(), engine.kind().c_str(), engine.channels(), engine.classes(),
             joined(engine.class_names()).c_str(), deep.c_str(), plies::episode_rule_name(rule), vote_length);
    ROS_INFO("plies: %s -> %s, %s; commands on %s", reskin.c_str(), proba.c_str(), output.c_str(), commands.c_str());
    ClassifierNode node(nh, std::move(engine), rule, std::size_t(vote_length), drop_temperatures, reskin, commands,
                        output, proba);
    ros::spin();
  } catch (const std::exception& e) {
    ROS_FATAL("plies: %s", e.what());  // plies::Error names the file and what was expected
    return 1;
  }
  return 0;
}
