function [vaf, report] = lpvsid_validate(model, u, y, mu, varargin)
%LPVSID_VALIDATE Score a model on data: the VAF per output, in percent.
%
%   VAF = LPVSID_VALIDATE(MODEL, U, Y, MU, 'Name', Value, ...) simulates
%   MODEL (a struct as lpvsid_identify returns it, or any struct with the
%   PBSID toolbox's A = [A1 ... Am], B, C, D, K and m) from the inputs U and
%   scheduling MU and scores it against the measured outputs Y (samples x
%   channels each; cell arrays for several experiments; MU = [] for an LTI
%   model), as `lpvsid validate` does: VAF = max(1 - var(y - yhat)/var(y),
%   0) * 100 per output (thesis eq. 2.5). [VAF, REPORT] also returns the
%   binary's report: vaf, closed_loop, meaningful (false for an unstable
%   or divergent simulation) and x0.
%
%   Options (the names of `lpvsid validate`'s flags without the dashes):
%     'x0'            'zero' (default), 'estimate' (least squares on the
%                     model's free response over the first samples) or a
%                     file of n numbers
%     'closed-loop'   validate in closed loop with this controller file
%                     (JSON, u = r + F y, as `lpvsid generate` writes it)
%     'reference'     with 'closed-loop': the excitation r (CSV file);
%                     default r = u - F y from the data
%     'score-anyway'  true: a VAF even when it is not meaningful, with a
%                     warning
%   Errors of the binary are MATLAB errors (lpvsid:cli) with its message.
%
%   See also LPVSID_IDENTIFY, LPVSID_SIMULATE.
if nargin < 3
  error('lpvsid:usage', 'lpvsid: usage: vaf = lpvsid_validate(model, u, y, mu, ''Name'', Value, ...)');
end
if nargin < 4
  mu = [];
end
[args, p] = lpvsid_options(varargin, {'model', 'data', 'json'});
if ~isempty(fieldnames(p))
  error('lpvsid:options', 'lpvsid: options model, data and json are set by lpvsid_validate itself');
end
[dir, cleanup] = lpvsid_scratch(); %#ok<ASGLU>
file = lpvsid_write_model(model, dir);
data = lpvsid_write_data(dir, 'data', u, y, mu);
out = lpvsid_call([{'validate', '--model', file}, data, args, {'--json'}]);
report = jsondecode(out);
vaf = report.vaf(:)';
end
