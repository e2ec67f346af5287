<?xml version="1.0" encoding="UTF-8"?>
<!-- The rescue robot of Fig. 1/2 (the bundled design `rescue`) as a BehaviorTree.CPP v4 tree.
     Each guard `when c: P` is a ReactiveSequence(c, P): the condition is re-checked every tick
     and a running P is halted when it fails. `move` is an external choice: the attribute
     generate="candidate_edges" makes `go` its template (an edlc extension of leaf attributes).
     Import it with `edlc xbt import datasets/xbt/rescue-btcpp.xml -o rescue-bt.json` and run it
     with `edlc simulate` and the option design (see datasets/xbt/README.md). -->
<root BTCPP_format="4" main_tree_to_execute="rescue-btcpp">
  <BehaviorTree ID="rescue-btcpp">
    <Fallback name="rescue-robot">
      <ReactiveSequence name="home">
        <Condition ID="at_home"/>
        <Sequence>
          <Action ID="home_visit"/>
          <ReactiveSequence>
            <Condition ID="carrying"/>
            <Action ID="drop_off"/>
          </ReactiveSequence>
        </Sequence>
      </ReactiveSequence>
      <ReactiveSequence name="rescue">
        <Condition ID="victim_located"/>
        <Action ID="pick_up"/>
      </ReactiveSequence>
      <ReactiveSequence name="return">
        <Condition ID="carrying"/>
        <Sequence>
          <Action ID="target_home"/>
          <SubTree ID="Move" name="move"/>
        </Sequence>
      </ReactiveSequence>
      <Sequence name="explore">
        <Action ID="target_victim"/>
        <SubTree ID="Move" name="move"/>
      </Sequence>
    </Fallback>
  </BehaviorTree>

  <BehaviorTree ID="Move">
    <Action ID="go" generate="candidate_edges"/>
  </BehaviorTree>

  <TreeNodesModel>
    <Condition ID="at_home"/>
    <Condition ID="carrying"/>
    <Condition ID="victim_located"/>
    <Action ID="home_visit"/>
    <Action ID="drop_off"/>
    <Action ID="pick_up"/>
    <Action ID="target_home"/>
    <Action ID="target_victim"/>
    <Action ID="go"/>
  </TreeNodesModel>
</root>
