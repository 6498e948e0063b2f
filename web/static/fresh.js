// Orders a widget's status polls against its own changes to the same state.
//
// A poll answer that left the server before the widget's newest change was applied carries the
// state the user has just changed (an old speed, camera or toggle); applied, it would put that
// back into the controls and the next action would send it. The server answers the two kinds of
// request on separate connections, so arrival order says nothing: a poll sent before the newest
// change, or while a change is in flight, is stale and its answer is dropped.

export class Freshness {
  constructor() {
    this.epoch = 0;
    this.inFlight = 0;
  }

  /** Run `request` (a change) and return its answer; polls sent before it become stale. */
  async change(request) {
    this.epoch += 1;
    this.inFlight += 1;
    try {
      return await request();
    } finally {
      this.inFlight -= 1;
    }
  }

  /** Run `request` (a poll) and return its answer, or null when a change made it stale. */
  async poll(request) {
    const epoch = this.inFlight > 0 ? -1 : this.epoch;
    const answer = await request();
    return epoch === this.epoch ? answer : null;
  }
}
